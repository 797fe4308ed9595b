//! Every WGSL kernel parses and validates with naga (no GPU needed), joined with its shared declarations by
//! the library's own `// #import` join, and every Pod struct of src/bank/gpu/layout.rs has exactly the size
//! and field offsets of its WGSL declaration.
use mmae::bank::gpu::{layout, shaders};
use std::path::PathBuf;

fn parse(name: &str) -> naga::Module {
    let src = shaders::kernel(name).unwrap();
    naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&src)))
}

#[test]
fn all_shaders_validate() {
    for (name, _) in shaders::KERNELS {
        let module = parse(name);
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}: {e:?}"));
        assert!(module.entry_points.iter().any(|ep| ep.name == "main"), "{name}: entry point must be `main`");
    }
}

/// A shader file on disk that the engine does not embed would silently never run (or never be validated).
#[test]
fn every_shader_file_is_registered() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("shaders");
    for (sub, table) in [("", shaders::KERNELS), ("shared", shaders::SHARED)] {
        for e in std::fs::read_dir(dir.join(sub)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().and_then(|x| x.to_str()) == Some("wgsl") {
                let stem = p.file_stem().unwrap().to_str().unwrap();
                let (_, embedded) =
                    table.iter().find(|(n, _)| *n == stem).unwrap_or_else(|| panic!("{} is not in shaders.rs", p.display()));
                assert_eq!(*embedded, std::fs::read_to_string(&p).unwrap(), "{stem}");
            }
        }
    }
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
    let m = parse("step");
    pin!(m, Params, n, stride, base, part_base, k, n_parts, _pad0, _pad1, floor_ln, inv_qref, inv_rref, _pad2);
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
