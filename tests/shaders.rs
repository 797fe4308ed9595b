//! Every WGSL kernel parses and validates with naga (no GPU needed), joined with its shared declarations by
//! the library's own `// #import` join; each kernel's binding table (crates/mmae-core/src/bank/gpu/shaders.rs, from which the
//! engine builds its layouts) equals naga's reflection of the shader; and every Pod struct of
//! crates/mmae-core/src/bank/gpu/layout.rs has exactly the size and field offsets of its WGSL declaration.
use mmae_core::bank::gpu::{layout, shaders};
use std::path::PathBuf;

fn parse(name: &str) -> naga::Module {
    let src = shaders::kernel(name).unwrap();
    naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&src)))
}

#[test]
fn all_shaders_validate() {
    for k in shaders::KERNELS.iter() {
        let name = k.name;
        let module = parse(name);
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}: {e:?}"));
        assert!(module.entry_points.iter().any(|ep| ep.name == "main"), "{name}: entry point must be `main`");
    }
}

/// A shader file on disk that the engine does not embed would silently never run (or never be validated),
/// and a registered name without its file would not compile; the two lists must be the same set.
#[test]
fn every_shader_file_is_registered() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("shaders");
    let shared: Vec<&str> = shaders::SHARED.iter().map(|(n, _)| *n).collect();
    // kernels live in a folder per hypothesis-filter kind plus reductions/; the folder is the name's prefix
    let mut subs: Vec<(String, Vec<&str>)> = vec![("shared".into(), shared)];
    for k in shaders::KERNELS.iter() {
        let (sub, stem) = k.name.split_once('/').expect("kernel names are FOLDER/STEM");
        match subs.iter_mut().find(|(s, _)| s == sub) {
            Some((_, v)) => v.push(stem),
            None => subs.push((sub.into(), vec![stem])),
        }
    }
    let mut folders: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .map(|p| p.file_name().unwrap().to_str().unwrap().to_string())
        .collect();
    folders.sort();
    let mut named: Vec<String> = subs.iter().map(|(s, _)| s.clone()).collect();
    named.sort();
    assert_eq!(folders, named, "folders of shaders/ vs the kernels' prefixes");
    let loose = std::fs::read_dir(&dir).unwrap().filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "wgsl")).count();
    assert_eq!(loose, 0, "a .wgsl directly in shaders/ belongs in a kind's folder, reductions/ or shared/");
    for (sub, table) in subs {
        let mut on_disk: Vec<String> = std::fs::read_dir(dir.join(&sub))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().and_then(|x| x.to_str()) == Some("wgsl"))
            .map(|p| p.file_stem().unwrap().to_str().unwrap().to_string())
            .collect();
        on_disk.sort();
        let mut registered: Vec<String> = table.iter().map(|s| s.to_string()).collect();
        registered.sort();
        assert_eq!(on_disk, registered, "shaders/{sub}: files on disk vs the table in shaders.rs");
    }
}

/// (slot, name, access) of every `@group(0) @binding(n)` global of a kernel, as naga reads the WGSL.
fn reflected_bindings(module: &naga::Module) -> Vec<(u32, String, shaders::Access)> {
    let mut out = Vec::new();
    for (_, g) in module.global_variables.iter() {
        let Some(rb) = &g.binding else { continue };
        assert_eq!(rb.group, 0, "{:?}: only group 0 is used", g.name);
        let access = match g.space {
            naga::AddressSpace::Uniform => shaders::Access::Uniform,
            naga::AddressSpace::Storage { access } if access.contains(naga::StorageAccess::STORE) => shaders::Access::ReadWrite,
            naga::AddressSpace::Storage { .. } => shaders::Access::Read,
            other => panic!("{:?}: unexpected address space {other:?}", g.name),
        };
        out.push((rb.binding, g.name.clone().unwrap(), access));
    }
    out.sort_by_key(|b| b.0);
    out
}

/// The binding table the engine builds its layouts from is exactly what each shader declares.
#[test]
fn binding_tables_match_the_shaders() {
    for k in shaders::KERNELS.iter() {
        let table: Vec<(u32, String, shaders::Access)> = k.bindings.iter().map(|b| (b.slot, b.name.to_string(), b.access)).collect();
        assert_eq!(reflected_bindings(&parse(k.name)), table, "kernel {}", k.name);
    }
}

/// The reflection above tells a read-only binding from a read-write one (so the comparison can fail).
#[test]
fn reflection_sees_access_and_slots() {
    let m = naga::front::wgsl::parse_str(
        "@group(0) @binding(2) var<storage, read> a: array<f32>;\n@group(0) @binding(5) var<storage, read_write> b: array<f32>;\n\
         @compute @workgroup_size(1) fn main() { b[0] = a[0]; }",
    )
    .unwrap();
    assert_eq!(reflected_bindings(&m), vec![(2, "a".to_string(), shaders::Access::Read), (5, "b".to_string(), shaders::Access::ReadWrite)]);
}

/// (field name, byte offset) of a WGSL struct, and its size.
fn wgsl_struct(module: &naga::Module, name: &str) -> (Vec<(String, u32)>, u32) {
    for (_, ty) in module.types.iter() {
        if ty.name.as_deref() == Some(name) {
            if let naga::TypeInner::Struct { members, span } = &ty.inner {
                return (members.iter().map(|m| (m.name.clone().unwrap(), m.offset)).collect(), *span);
            }
        }
    }
    panic!("struct {name} not in the shader")
}

macro_rules! pin {
    ($module:expr, $ty:ident, $($field:ident),+) => {{
        let (members, span) = wgsl_struct(&$module, stringify!($ty));
        assert_eq!(span as usize, std::mem::size_of::<layout::$ty>(), "size of {}", stringify!($ty));
        let rust: Vec<(String, u32)> = vec![$((stringify!($field).to_string(), std::mem::offset_of!(layout::$ty, $field) as u32)),+];
        assert_eq!(members, rust, "fields of {}", stringify!($ty));
    }};
}

#[test]
fn pod_structs_match_wgsl() {
    let m = parse("bias/step");
    pin!(
        m, Params, n, stride, base, part_base, k, n_parts, _pad0, _pad1, floor_ln, inv_qref, inv_rref, kind_f, kind_u, kind_f2, _pad2,
        _pad3
    );
    pin!(m, Partial, m, idx, s, sq, sq2, sr, sr2, sbx, sby, sbz, _pad0, _pad1);
    pin!(
        m, Totals, sub, post, cq, cr, m, map_idx, map_p, s, q_mean, q_var, r_mean, r_var, bx, by, bz, shift, post_shift, _pad0, _pad1,
        _pad2
    );
    // the column constants and the workgroup size
    let src = shaders::join("// #import bank_layout").unwrap();
    for (name, v) in [
        ("COL_BX", layout::COL_BX),
        ("COL_BY", layout::COL_BY),
        ("COL_BZ", layout::COL_BZ),
        ("COL_P", layout::COL_P),
        ("COL_LW", layout::COL_LW),
        ("COL_Q", layout::COL_Q),
        ("COL_R", layout::COL_R),
        ("N_COLS", layout::N_COLS),
        ("WG", layout::WG),
    ] {
        assert!(src.contains(&format!("const {name}: u32 = {v}u;")), "{name} = {v} not in bank_layout.wgsl");
    }
}
