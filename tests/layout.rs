//! Every struct in `gpu::shared` against the compiled SPIR-V: same member
//! names in the same order, same byte offsets, same size. A struct that no
//! shader declares fails too, so the check cannot pass vacuously.

use std::collections::HashMap;

use flowmc::gpu::shaders::SHADERS;
use flowmc::gpu::shared::ALL;
use rspirv::dr::{Module, Operand};
use rspirv::spirv::{Decoration, Op};

struct Found {
    names: Vec<String>,
    offsets: Vec<u32>,
    size: Option<u32>,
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
        Op::TypeArray => {
            let len_id = id(&inst.operands[1]);
            let len = m
                .types_global_values
                .iter()
                .find(|i| i.result_id == Some(len_id))
                .map(|c| lit(&c.operands[0]))
                .expect("array length");
            Some(strides[&ty] * len)
        }
        Op::TypeStruct => {
            let last = inst.operands.len() as u32 - 1;
            Some(offsets[&(ty, last)] + size_of(m, id(&inst.operands[last as usize]), offsets, strides)?)
        }
        other => panic!("no size rule for {other:?}"),
    }
}

fn structs_in(words: &[u32]) -> HashMap<String, Vec<Found>> {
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
            size: size_of(&m, ty, &offsets, &strides),
        });
    }
    out
}

#[test]
fn host_structs_match_the_compiled_shaders() {
    let mut seen = HashMap::new();
    for blob in SHADERS {
        for (name, found) in structs_in(&blob.debug_words()) {
            seen.entry(name).or_insert_with(Vec::new).extend(found.into_iter().map(|f| (blob.name, f)));
        }
    }
    for layout in ALL {
        let found = seen
            .get(layout.glsl_name)
            .unwrap_or_else(|| panic!("struct {} is declared by no shader", layout.glsl_name));
        for (shader, f) in found {
            let names: Vec<&str> = layout.members.iter().map(|m| m.0).collect();
            let offsets: Vec<u32> = layout.members.iter().map(|m| m.1 as u32).collect();
            assert_eq!(f.names, names, "{} in {shader}: member names", layout.glsl_name);
            assert_eq!(f.offsets, offsets, "{} in {shader}: offsets", layout.glsl_name);
            assert_eq!(f.size, Some(layout.size as u32), "{} in {shader}: size", layout.glsl_name);
        }
    }
}

#[test]
fn the_checker_notices_a_wrong_offset() {
    // The same SPIR-V read with a deliberately wrong expectation must differ.
    let blob = SHADERS.iter().find(|s| s.name == "resolve").expect("resolve shader");
    let found = &structs_in(&blob.debug_words())["ResolveParams"][0];
    assert_eq!(found.offsets, [0, 4, 8, 12]);
    assert_ne!(found.offsets, [0, 4, 8, 16]);
}
