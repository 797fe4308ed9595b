//! The WGSL sources, embedded in the binary, and the `// #import NAME` join (vello-style: a line
//! `// #import bank_layout` is replaced by shaders/shared/bank_layout.wgsl; the attitude kernels import
//! shaders/shared/attitude.wgsl too).

//!
//! Each kernel's bindings are declared once, in [`KERNELS`]: the engine builds its bind-group layouts and
//! bind groups from that table (by buffer name, never by slot number), and tests/shaders.rs checks the
//! table against naga's reflection of each .wgsl (slot, name, address space and access), so the table,
//! the shaders and the engine cannot drift apart.

/// How a kernel sees one of its buffers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// `var<uniform>`.
    Uniform,
    /// `var<storage, read>`.
    Read,
    /// `var<storage, read_write>`.
    ReadWrite,
}

/// One `@group(0) @binding(slot) var<access> name` of a kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Binding {
    pub slot: u32,
    pub name: &'static str,
    pub access: Access,
}

/// A kernel: its name (the file shaders/NAME.wgsl: `KIND/step` per hypothesis-filter kind, `reductions/*`
/// shared by every kind; entry point `main`), source and bindings.
#[derive(Debug, Clone, Copy)]
pub struct Kernel {
    pub name: &'static str,
    pub source: &'static str,
    pub bindings: &'static [Binding],
}

const fn b(slot: u32, name: &'static str, access: Access) -> Binding {
    Binding { slot, name, access }
}

/// The buffers, by the names the shaders give them: `params` (the chunk's [`super::layout::Params`]),
/// `state` (the chunk's SoA columns), `samples` (the block), `parts` (per-workgroup partials), `tot`
/// (the block's [`super::layout::Totals`]).
const PARAMS: Binding = b(0, "params", Access::Uniform);

/// Every step kernel's bindings (each kind's step reads and writes the same buffers).
const STEP_BINDINGS: &[Binding] =
    &[PARAMS, b(1, "state", Access::ReadWrite), b(2, "samples", Access::Read), b(3, "parts", Access::ReadWrite), b(4, "tot", Access::Read)];

/// Kernels (shaders/KIND/step.wgsl per kind, shaders/reductions/*.wgsl shared), one entry point `main`
/// each: a block runs its kind's step kernel (`bias/step`, `attitude/step`, `attitude/calibrated`), then the shared
/// `reductions/reduce_lse`, `reductions/moments` and `reductions/reduce_moments`.
pub const KERNELS: [Kernel; 7] = [
    Kernel { name: "bias/step", source: include_str!("../../../../../shaders/bias/step.wgsl"), bindings: STEP_BINDINGS },
    Kernel {
        name: "reductions/reduce_lse",
        source: include_str!("../../../../../shaders/reductions/reduce_lse.wgsl"),
        bindings: &[PARAMS, b(3, "parts", Access::Read), b(4, "tot", Access::ReadWrite)],
    },
    Kernel {
        name: "reductions/moments",
        source: include_str!("../../../../../shaders/reductions/moments.wgsl"),
        bindings: &[PARAMS, b(1, "state", Access::Read), b(3, "parts", Access::ReadWrite), b(4, "tot", Access::Read)],
    },
    Kernel { name: "attitude/step", source: include_str!("../../../../../shaders/attitude/step.wgsl"), bindings: STEP_BINDINGS },
    Kernel {
        name: "attitude/calibrated",
        source: include_str!("../../../../../shaders/attitude/calibrated.wgsl"),
        bindings: STEP_BINDINGS,
    },
    Kernel {
        name: "composite/step",
        source: include_str!("../../../../../shaders/composite/step.wgsl"),
        bindings: &[PARAMS, b(1, "state", Access::ReadWrite), b(2, "samples", Access::Read)],
    },
    Kernel {
        name: "reductions/reduce_moments",
        source: include_str!("../../../../../shaders/reductions/reduce_moments.wgsl"),
        bindings: &[PARAMS, b(3, "parts", Access::Read), b(4, "tot", Access::ReadWrite)],
    },
];

/// The kernel called `name`.
pub fn find(name: &str) -> Result<&'static Kernel, String> {
    KERNELS.iter().find(|k| k.name == name).ok_or_else(|| format!("unknown kernel '{name}'"))
}

/// Shared declarations (shaders/shared/*.wgsl).
pub const SHARED: &[(&str, &str)] = &[
    ("bank_layout", include_str!("../../../../../shaders/shared/bank_layout.wgsl")),
    ("attitude", include_str!("../../../../../shaders/shared/attitude.wgsl")),
];

/// `src` with each `// #import NAME` line replaced by the shared file NAME; an unknown name is an error.
pub fn join(src: &str) -> Result<String, String> {
    let mut out = String::with_capacity(src.len() * 2);
    for line in src.lines() {
        match line.trim().strip_prefix("// #import ") {
            Some(name) => {
                let name = name.trim();
                let (_, shared) = SHARED.iter().find(|(n, _)| *n == name).ok_or_else(|| format!("unknown shader import '{name}'"))?;
                out.push_str(shared);
            }
            None => out.push_str(line),
        }
        out.push('\n');
    }
    Ok(out)
}

/// The joined source of kernel `name`.
pub fn kernel(name: &str) -> Result<String, String> {
    join(find(name)?.source)
}
