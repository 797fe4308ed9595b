//! Every WGSL shader parses and validates with naga (no GPU needed), with the shared declarations joined
//! in where a shader says `// #import NAME` (vello-style; the GPU engine will use the same join).
use std::path::PathBuf;

fn shader_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("shaders")
}

/// Source of `name` with its `// #import X` lines replaced by shaders/shared/X.wgsl.
fn joined(name: &str) -> String {
    let src = std::fs::read_to_string(shader_dir().join(name)).unwrap();
    src.lines()
        .map(|l| match l.trim().strip_prefix("// #import ") {
            Some(m) => std::fs::read_to_string(shader_dir().join("shared").join(format!("{}.wgsl", m.trim()))).unwrap(),
            None => l.to_string(),
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn all_shaders_validate() {
    let mut count = 0;
    for e in std::fs::read_dir(shader_dir()).unwrap() {
        let p = e.unwrap().path();
        if p.extension().and_then(|x| x.to_str()) != Some("wgsl") {
            continue;
        }
        let name = p.file_name().unwrap().to_str().unwrap().to_string();
        let src = joined(&name);
        let module = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(&src)));
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
            .validate(&module)
            .unwrap_or_else(|e| panic!("{name}: {e:?}"));
        assert!(module.entry_points.iter().any(|ep| ep.name == "main"), "{name}: entry point must be `main`");
        count += 1;
    }
    assert!(count >= 1, "no shaders found");
}
