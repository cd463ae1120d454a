//! Every struct in `gpu::shared` against the compiled SPIR-V: same member
//! names in the same order, same byte offsets and types, same size, and
//! every runtime array of it strided by that size. Both directions: a host
//! struct that no shader declares fails, and so does a struct of
//! glsl/common.glsl that the host list lacks. Constants that live on both
//! sides (flags, the traversal stack depth, the no-hit code) are compared
//! with the GLSL source.

use std::collections::HashMap;

use flowmc::gpu::shaders::SHADERS;
use flowmc::gpu::shared::{ALL, StructLayout};
use rspirv::dr::{Module, Operand};
use rspirv::spirv::{Decoration, Op};

struct Found {
    names: Vec<String>,
    offsets: Vec<u32>,
    types: Vec<String>,
    size: Option<u32>,
}

/// The length of an OpTypeArray (its length operand is a constant's id).
fn array_len(m: &Module, array: &rspirv::dr::Instruction) -> u32 {
    let len_id = id(&array.operands[1]);
    m.types_global_values
        .iter()
        .find(|i| i.result_id == Some(len_id))
        .map(|c| lit(&c.operands[0]))
        .expect("array length")
}

/// A SPIR-V type in GLSL words: uint, float, uvec2, vec4, uint[8], Name, Name[].
fn type_name(m: &Module, ty: u32, names: &HashMap<u32, String>) -> String {
    let inst = m.types_global_values.iter().find(|i| i.result_id == Some(ty)).expect("type");
    match inst.class.opcode {
        Op::TypeInt => if lit(&inst.operands[1]) == 0 { "uint" } else { "int" }.to_owned(),
        Op::TypeFloat => "float".to_owned(),
        Op::TypeBool => "bool".to_owned(),
        Op::TypeVector => {
            let prefix = match type_name(m, id(&inst.operands[0]), names).as_str() {
                "uint" => "u",
                "int" => "i",
                _ => "",
            };
            format!("{prefix}vec{}", lit(&inst.operands[1]))
        }
        Op::TypeArray => format!("{}[{}]", type_name(m, id(&inst.operands[0]), names), array_len(m, inst)),
        Op::TypeRuntimeArray => format!("{}[]", type_name(m, id(&inst.operands[0]), names)),
        Op::TypeStruct => names.get(&ty).cloned().unwrap_or_default(),
        other => format!("{other:?}"),
    }
}

fn id(o: &Operand) -> u32 {
    match o {
        Operand::IdRef(i) => *i,
        other => panic!("expected an id, got {other:?}"),
    }
}

fn lit(o: &Operand) -> u32 {
    match o {
        Operand::LiteralBit32(v) => *v,
        other => panic!("expected a literal, got {other:?}"),
    }
}

/// Byte size of a type under explicit layout (scalars, vectors, arrays, structs).
/// `None` for runtime arrays (and structs ending in one).
fn size_of(m: &Module, ty: u32, offsets: &HashMap<(u32, u32), u32>, strides: &HashMap<u32, u32>) -> Option<u32> {
    let inst = m.types_global_values.iter().find(|i| i.result_id == Some(ty)).expect("type");
    match inst.class.opcode {
        Op::TypeInt | Op::TypeFloat => Some(lit(&inst.operands[0]) / 8),
        Op::TypeVector => Some(size_of(m, id(&inst.operands[0]), offsets, strides)? * lit(&inst.operands[1])),
        Op::TypeRuntimeArray => None,
        Op::TypeArray => Some(strides[&ty] * array_len(m, inst)),
        Op::TypeStruct => {
            let last = inst.operands.len() as u32 - 1;
            Some(offsets[&(ty, last)] + size_of(m, id(&inst.operands[last as usize]), offsets, strides)?)
        }
        other => panic!("no size rule for {other:?}"),
    }
}

/// The structs of a module, and the strides of runtime arrays of named structs.
fn structs_in(words: &[u32]) -> HashMap<String, Vec<Found>> {
    structs_and_strides(words).0
}

/// Structs by name, and (element struct name, stride) of each runtime array.
type StructsAndStrides = (HashMap<String, Vec<Found>>, Vec<(String, u32)>);

fn structs_and_strides(words: &[u32]) -> StructsAndStrides {
    let m = rspirv::dr::load_words(words).expect("valid SPIR-V");
    let mut names = HashMap::new();
    let mut member_names: HashMap<(u32, u32), String> = HashMap::new();
    for i in &m.debug_names {
        match i.class.opcode {
            Op::Name => {
                if let Operand::LiteralString(s) = &i.operands[1] {
                    names.insert(id(&i.operands[0]), s.clone());
                }
            }
            Op::MemberName => {
                if let Operand::LiteralString(s) = &i.operands[2] {
                    member_names.insert((id(&i.operands[0]), lit(&i.operands[1])), s.clone());
                }
            }
            _ => {}
        }
    }
    let mut offsets = HashMap::new();
    let mut strides = HashMap::new();
    for i in &m.annotations {
        if i.class.opcode == Op::MemberDecorate && i.operands[2] == Operand::Decoration(Decoration::Offset) {
            offsets.insert((id(&i.operands[0]), lit(&i.operands[1])), lit(&i.operands[3]));
        }
        if i.class.opcode == Op::Decorate && i.operands[1] == Operand::Decoration(Decoration::ArrayStride) {
            strides.insert(id(&i.operands[0]), lit(&i.operands[2]));
        }
    }
    let mut out: HashMap<String, Vec<Found>> = HashMap::new();
    for t in m.types_global_values.iter().filter(|i| i.class.opcode == Op::TypeStruct) {
        let ty = t.result_id.expect("struct id");
        let Some(name) = names.get(&ty) else { continue };
        let n = t.operands.len() as u32;
        if (0..n).any(|k| !offsets.contains_key(&(ty, k))) {
            continue; // a struct without explicit layout (function-local copy)
        }
        out.entry(name.clone()).or_default().push(Found {
            names: (0..n).map(|k| member_names.get(&(ty, k)).cloned().unwrap_or_default()).collect(),
            offsets: (0..n).map(|k| offsets[&(ty, k)]).collect(),
            types: (0..n).map(|k| type_name(&m, id(&t.operands[k as usize]), &names)).collect(),
            size: size_of(&m, ty, &offsets, &strides),
        });
    }
    let mut array_strides = Vec::new();
    for t in m.types_global_values.iter().filter(|i| i.class.opcode == Op::TypeRuntimeArray) {
        let elem = id(&t.operands[0]);
        if let (Some(name), Some(stride)) = (names.get(&elem), strides.get(&t.result_id.expect("id"))) {
            array_strides.push((name.clone(), *stride));
        }
    }
    (out, array_strides)
}

/// `struct Name {` declarations of a GLSL file.
fn glsl_structs(text: &str) -> Vec<String> {
    text.lines()
        .filter_map(|l| l.trim().strip_prefix("struct "))
        .filter_map(|rest| rest.strip_suffix('{').map(|n| n.trim().to_owned()))
        .collect()
}

/// `const uint NAME = VALUE;` declarations of every GLSL file (decimal or hex, `u` suffix).
fn glsl_uint_constants() -> HashMap<String, u32> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("glsl");
    let mut out = HashMap::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let text = std::fs::read_to_string(e.unwrap().path()).unwrap();
        for l in text.lines() {
            let Some(rest) = l.trim().strip_prefix("const uint ") else { continue };
            let Some((name, value)) = rest.split_once('=') else { continue };
            let v = value.split(';').next().unwrap().trim().trim_end_matches('u');
            let v = match v.strip_prefix("0x") {
                Some(hex) => u32::from_str_radix(hex, 16),
                None => v.parse(),
            };
            if let Ok(v) = v {
                out.insert(name.trim().to_owned(), v);
            }
        }
    }
    out
}

/// What differs between a host layout and a struct found in SPIR-V.
fn mismatches(layout: &StructLayout, f: &Found) -> Vec<String> {
    let names: Vec<&str> = layout.members.iter().map(|m| m.0).collect();
    let offsets: Vec<u32> = layout.members.iter().map(|m| m.1 as u32).collect();
    let types: Vec<&str> = layout.members.iter().map(|m| m.2).collect();
    let mut out = Vec::new();
    if f.names != names {
        out.push(format!("member names {:?} vs host {names:?}", f.names));
    }
    if f.offsets != offsets {
        out.push(format!("offsets {:?} vs host {offsets:?}", f.offsets));
    }
    if f.types != types {
        out.push(format!("member types {:?} vs host {types:?}", f.types));
    }
    if f.size != Some(layout.size as u32) {
        out.push(format!("size {:?} vs host {}", f.size, layout.size));
    }
    out
}

#[test]
fn host_structs_match_the_compiled_shaders() {
    let mut seen = HashMap::new();
    let mut strides: Vec<(&str, String, u32)> = Vec::new();
    for blob in SHADERS {
        let (found, arrays) = structs_and_strides(&blob.debug_words());
        for (name, found) in found {
            seen.entry(name).or_insert_with(Vec::new).extend(found.into_iter().map(|f| (blob.name, f)));
        }
        strides.extend(arrays.into_iter().map(|(n, s)| (blob.name, n, s)));
    }
    for layout in ALL {
        let found = seen
            .get(layout.glsl_name)
            .unwrap_or_else(|| panic!("struct {} is declared by no shader", layout.glsl_name));
        for (shader, f) in found {
            let wrong = mismatches(layout, f);
            assert!(wrong.is_empty(), "{} in {shader}: {}", layout.glsl_name, wrong.join("; "));
        }
        for (shader, _, stride) in strides.iter().filter(|(_, n, _)| n == layout.glsl_name) {
            assert_eq!(*stride, layout.size as u32, "{}[] in {shader}: array stride", layout.glsl_name);
        }
    }
    // Arrays of the structs that are most read through addresses are really checked.
    for name in ["Segment", "SegmentNode", "LineGray"] {
        assert!(strides.iter().any(|(_, n, _)| n == name), "no runtime array of {name} found");
    }
}

#[test]
fn every_shared_glsl_struct_has_a_host_copy() {
    let text = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("glsl/common.glsl"))
        .expect("glsl/common.glsl");
    let declared = glsl_structs(&text);
    assert!(declared.len() >= 10, "{declared:?}");
    let host: Vec<&str> = ALL.iter().map(|l| l.glsl_name).collect();
    for name in &declared {
        assert!(host.contains(&name.as_str()), "glsl/common.glsl declares {name}, gpu::shared::ALL lacks it");
    }
    for name in host {
        assert!(declared.iter().any(|d| d == name), "gpu::shared::ALL has {name}, glsl/common.glsl does not");
    }
}

#[test]
fn constants_shared_with_the_shaders_agree() {
    let c = glsl_uint_constants();
    for (name, host) in [
        ("BVH_STACK", flowmc::bvh::MAX_DEPTH as u32),
        ("NO_HIT", u32::MAX),
        ("RESOLVE_FLAG_CLAMP", flowmc::gpu::shared::RESOLVE_FLAG_CLAMP),
        ("WOS_FLAG_OPAQUE", flowmc::gpu::shared::WOS_FLAG_OPAQUE),
        ("WOS_CACHE_WALK", flowmc::gpu::shared::WOS_CACHE_WALK),
        ("WOS_CACHE_RESOLVE", flowmc::gpu::shared::WOS_CACHE_RESOLVE),
        ("WOS_FLAG_INDEPENDENT", flowmc::gpu::shared::WOS_FLAG_INDEPENDENT),
        ("LIC_FLAG_HANN", flowmc::gpu::shared::LIC_FLAG_HANN),
        ("LIC_FLAG_SPEED", flowmc::gpu::shared::LIC_FLAG_SPEED),
        ("LIC_FLAG_RAMP", flowmc::gpu::shared::LIC_FLAG_RAMP),
        ("LIC_FLAG_WRAP_X", flowmc::gpu::shared::LIC_FLAG_WRAP_X),
        ("LIC_FLAG_WRAP_Y", flowmc::gpu::shared::LIC_FLAG_WRAP_Y),
        ("WOS_FLAG_WRAP_X", flowmc::gpu::shared::WOS_FLAG_WRAP_X),
        ("WOS_FLAG_WRAP_Y", flowmc::gpu::shared::WOS_FLAG_WRAP_Y),
        ("PT_MATERIAL_PLASTIC", flowmc::gpu::shared::PT_MATERIAL_PLASTIC),
        ("PT_MATERIAL_CONDUCTOR", flowmc::gpu::shared::PT_MATERIAL_CONDUCTOR),
        ("PT_MATERIAL_DIFFUSE", flowmc::gpu::shared::PT_MATERIAL_DIFFUSE),
        ("PT_FLAG_AREA_SAMPLING", flowmc::gpu::shared::PT_FLAG_AREA_SAMPLING),
        ("PT_FLAG_INDEPENDENT", flowmc::gpu::shared::PT_FLAG_INDEPENDENT),
        ("STRIP_WALL_A", flowmc::gpu::shared::STRIP_WALL_A),
        ("STRIP_TOP_0", flowmc::gpu::shared::STRIP_TOP_0),
        ("STRIP_TOP_1", flowmc::gpu::shared::STRIP_TOP_1),
        ("STRIP_WALL_B", flowmc::gpu::shared::STRIP_WALL_B),
    ]
    .into_iter()
    .chain(flowmc::gpu::shared::GRID_CONSTANTS.iter().copied())
    {
        assert_eq!(c.get(name), Some(&host), "GLSL constant {name}");
    }
}

#[test]
fn the_checker_notices_wrong_layouts() {
    // The checker itself, run on deliberately wrong host layouts of a struct
    // the resolve shader declares: each wrong one must be reported.
    let blob = SHADERS.iter().find(|s| s.name == "resolve").expect("resolve shader");
    let found = &structs_in(&blob.debug_words())["ResolveParams"][0];
    let right = flowmc::gpu::shared::ResolveParams::LAYOUT;
    assert!(mismatches(&right, found).is_empty(), "{:?}", mismatches(&right, found));
    let m = right.members;
    let offset: &'static [(&str, usize, &str)] = Box::leak(vec![m[0], m[1], m[2], (m[3].0, m[3].1 + 4, m[3].2)].into());
    let ty: &'static [(&str, usize, &str)] = Box::leak(vec![m[0], m[1], (m[2].0, m[2].1, "uint"), m[3]].into());
    let name: &'static [(&str, usize, &str)] = Box::leak(vec![m[1], m[0], m[2], m[3]].into());
    for (what, wrong) in [
        ("offset", StructLayout { members: offset, ..right }),
        ("type", StructLayout { members: ty, ..right }),
        ("order", StructLayout { members: name, ..right }),
        ("size", StructLayout { size: right.size + 16, ..right }),
    ] {
        assert!(!mismatches(&wrong, found).is_empty(), "a wrong {what} passed the checker");
    }
}

/// The `LocalSize` execution mode of an entry point's SPIR-V.
fn local_size(words: &[u32]) -> [u32; 3] {
    let m = rspirv::dr::load_words(words).expect("SPIR-V");
    m.execution_modes
        .iter()
        .find(|i| matches!(i.operands.get(1), Some(Operand::ExecutionMode(rspirv::spirv::ExecutionMode::LocalSize))))
        .map(|i| [lit(&i.operands[2]), lit(&i.operands[3]), lit(&i.operands[4])])
        .expect("LocalSize")
}

#[test]
fn workgroup_sizes_the_host_dispatches_with_are_the_shaders_own() {
    use flowmc::render::runner::PERSISTENT_LOCAL;
    let [lx, ly] = flowmc::render::lic::LIC_GROUP;
    for (entry, want) in [
        ("wos", [PERSISTENT_LOCAL, 1, 1]),
        ("wos_cache", [flowmc::render::wos_cache::CACHE_LOCAL, 1, 1]),
        ("pt", [PERSISTENT_LOCAL, 1, 1]),
        ("lic", [lx, ly, 1]),
        ("resolve", [flowmc::render::accumulate::RESOLVE_LOCAL, 1, 1]),
    ] {
        let blobs: Vec<_> = SHADERS.iter().filter(|s| s.name == entry).collect();
        assert!(!blobs.is_empty(), "no shader {entry}");
        for b in blobs {
            assert_eq!(local_size(&b.debug_words()), want, "{entry}: local size");
        }
    }
    // The reader sees a wrong size as wrong.
    assert_ne!(local_size(&SHADERS.iter().find(|s| s.name == "lic").unwrap().debug_words()), [PERSISTENT_LOCAL, 1, 1]);
}
