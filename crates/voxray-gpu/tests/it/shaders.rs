//! Every `.wgsl` file is parsed and validated with naga, without a GPU, and the files of each
//! module are joined in dependency order.

use std::collections::BTreeSet;
use voxray_gpu::shaders::{modules, source, TexelKind, BRICKS_FILE, FRAME_FILE, WGSL_FILES};

fn validate(name: &str, source: &str) -> naga::Module {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("{name} does not parse:\n{}", e.emit_to_string_with_path(source, name)));
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::default())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name} does not validate:\n{}", e.emit_to_string_with_path(source, name)));
    module
}

#[test]
fn every_wgsl_file_is_listed() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/shaders");
    let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
        .expect("src/")
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| n.ends_with(".wgsl"))
        .collect();
    on_disk.sort();
    let mut listed: Vec<String> = WGSL_FILES.iter().map(|(n, _)| n.to_string()).collect();
    listed.sort();
    assert_eq!(on_disk, listed, "shaders::WGSL_FILES must list every .wgsl file in src/shaders/");
    // The embedded text is the file's text.
    for (name, source) in WGSL_FILES {
        assert_eq!(std::fs::read_to_string(dir.join(name)).expect("read"), source, "{name}");
    }
}

#[test]
fn every_module_validates_and_every_file_is_in_one() {
    let modules = modules();
    for (name, files, source, entry) in &modules {
        let module = validate(&format!("{name} ({})", files.join(" + ")), source);
        let e = module.entry_points.iter().find(|e| e.name == *entry).unwrap_or_else(|| panic!("{name}: no {entry}"));
        assert_eq!(e.stage, naga::ShaderStage::Compute);
        assert_eq!(e.workgroup_size, [8, 8, 1]);
    }
    for (file, _) in WGSL_FILES {
        assert!(modules.iter().any(|(_, files, _, _)| files.contains(&file)), "{file} is in no validated module");
    }
    // The single-volume preludes are complete modules with the records and the page table of
    // bricked volumes before them.
    for kind in TexelKind::ALL {
        let (name, prelude) = kind.prelude();
        let joined = [source(FRAME_FILE), source(BRICKS_FILE), prelude].join("\n");
        validate(name, &joined);
    }
}

/// The text of `source` without its `//` comments.
fn code(source: &str) -> String {
    source.lines().map(|l| l.split_once("//").map_or(l, |(code, _)| code)).collect::<Vec<_>>().join("\n")
}

/// The names a file declares at module scope (declarations start at column 0 in these files,
/// after any attributes: `@group(0) @binding(1) var<uniform> frame: Frame;`).
fn declared(source: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for line in code(source).lines().filter(|l| !l.starts_with(char::is_whitespace)) {
        // `var<storage, read> name`: the address space is not a name.
        let line = match (line.find("var<"), line.find('>')) {
            (Some(open), Some(close)) if close > open => format!("{}var{}", &line[..open], &line[close + 1..]),
            _ => line.to_string(),
        };
        let mut words = line.split_whitespace().skip_while(|w| w.starts_with('@'));
        let (Some(kind), Some(name)) = (words.next(), words.next()) else { continue };
        let kind = kind.split('<').next().unwrap_or(kind);
        if ["fn", "struct", "const", "var", "alias", "override"].contains(&kind) {
            let end = name.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(name.len());
            out.insert(name[..end].to_string());
        }
    }
    out
}

/// The identifiers a file uses, leaving out field accesses (`x.name`) and names declared with a
/// type (`name: T`, struct members, parameters, typed locals), which are not module-scope uses.
fn used(source: &str) -> BTreeSet<String> {
    let text = code(source);
    let bytes = text.as_bytes();
    let mut out = BTreeSet::new();
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        if c.is_ascii_alphabetic() || c == b'_' {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
            let after = text[i..].trim_start();
            let field = start > 0 && bytes[start - 1] == b'.';
            if !field && !after.starts_with(':') {
                out.insert(text[start..i].to_string());
            }
        } else {
            i += 1;
        }
    }
    out
}

#[test]
fn every_module_joins_its_files_in_dependency_order() {
    for (name, files, _, _) in modules() {
        let declared_by: Vec<BTreeSet<String>> = files.iter().map(|f| declared(source(f))).collect();
        for (i, file) in files.iter().enumerate() {
            assert!(!declared_by[i].is_empty(), "{name}: {file} declares nothing (the parser above is off)");
            let uses = used(source(file));
            for (j, later) in files.iter().enumerate().skip(i + 1) {
                let ahead: Vec<&String> = uses.intersection(&declared_by[j]).collect();
                assert!(ahead.is_empty(), "{name}: {file} uses {ahead:?} from {later}, which is joined after it");
            }
        }
    }
}
