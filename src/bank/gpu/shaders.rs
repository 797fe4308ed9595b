//! The WGSL sources, embedded in the binary, and the `// #import NAME` join (vello-style: a line
//! `// #import bank_layout` is replaced by shaders/shared/bank_layout.wgsl).

/// Kernels (shaders/*.wgsl), one entry point `main` each, in the order a block runs them.
pub const KERNELS: &[(&str, &str)] = &[
    ("step", include_str!("../../../shaders/step.wgsl")),
    ("reduce_lse", include_str!("../../../shaders/reduce_lse.wgsl")),
    ("moments", include_str!("../../../shaders/moments.wgsl")),
    ("reduce_moments", include_str!("../../../shaders/reduce_moments.wgsl")),
];

/// Shared declarations (shaders/shared/*.wgsl).
pub const SHARED: &[(&str, &str)] = &[("bank_layout", include_str!("../../../shaders/shared/bank_layout.wgsl"))];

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
    let (_, src) = KERNELS.iter().find(|(n, _)| *n == name).ok_or_else(|| format!("unknown kernel '{name}'"))?;
    join(src)
}
