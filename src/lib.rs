//! flowmc: Monte Carlo 2D flow visualization (Tian & Günther, "Monte Carlo
//! Methods for 2D Flow Visualization"): diffusion-curve images by
//! Walk-on-Spheres, path-traced streamline strips, and the LIC and
//! evenly-spaced-lines baselines, on the GPU through Vulkan.
//!
//! The pipeline (docs/architecture.md): scene -> field -> topology -> streamlines ->
//! geometry -> gpu -> pass -> accumulate -> post -> output. Everything before
//! `gpu` is plain Rust on plain data; only `gpu` and `render` touch Vulkan.

pub mod batch;
pub mod bench;
pub mod bvh;
pub mod checkpoint;
pub mod compare;
pub mod error;
pub mod export;
pub mod field;
pub mod figure;
pub mod fuzzing;
pub mod geometry;
pub mod gpu;
pub mod info;
pub mod integrate;
pub mod job;
pub mod keys;
pub mod output;
pub mod raster;
pub mod reference;
pub mod render;
pub mod rng;
pub mod scene;
pub mod shared;
pub mod streamlines;
pub mod topology;

pub use error::Error;

/// The crate's dependency rule: top-level modules import each other without
/// a cycle (main → batch/compare → job → checkpoint/keys → scene → render →
/// geometry → streamlines → topology → integrate → field), read off the
/// sources' `crate::` paths. A test, so that a new import that closes
/// a loop fails here rather than in a reader's head.
#[cfg(test)]
mod architecture {
    use std::collections::{BTreeMap, BTreeSet};
    use std::path::Path;

    /// Top-level module → the top-level modules its non-test code names.
    fn module_graph() -> BTreeMap<String, BTreeSet<String>> {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let modules: BTreeSet<String> = std::fs::read_dir(&src)
            .unwrap()
            .filter_map(|e| {
                let name = e.unwrap().file_name().into_string().unwrap();
                let stem = name.strip_suffix(".rs").unwrap_or(&name).to_owned();
                (stem != "lib" && stem != "main").then_some(stem)
            })
            .collect();
        let mut graph = BTreeMap::new();
        let mut stack = vec![src.clone()];
        while let Some(dir) = stack.pop() {
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    stack.push(path);
                    continue;
                }
                if path.extension().is_none_or(|e| e != "rs") {
                    continue;
                }
                let rel = path.strip_prefix(&src).unwrap();
                let first = rel.components().next().unwrap().as_os_str().to_str().unwrap();
                let top = first.strip_suffix(".rs").unwrap_or(first).to_owned();
                if !modules.contains(&top) {
                    continue;
                }
                let text = std::fs::read_to_string(&path).unwrap();
                // Unit tests may reach anywhere; the rule is for the code.
                let code = text.split("#[cfg(test)]\nmod tests").next().unwrap();
                let deps: &mut BTreeSet<String> = graph.entry(top.clone()).or_default();
                for line in code.lines().filter(|l| !l.trim_start().starts_with("//")) {
                    let mut rest = line;
                    while let Some(i) = rest.find("crate::") {
                        rest = &rest[i + 7..];
                        let names: Vec<&str> = match rest.strip_prefix('{') {
                            Some(group) => group.split([',', '}']).map(str::trim).collect(),
                            None => vec![rest],
                        };
                        for n in names {
                            let name: String = n.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                            if modules.contains(&name) && name != top {
                                deps.insert(name);
                            }
                        }
                    }
                }
            }
        }
        graph
    }

    /// A cycle through `start`, if there is one.
    fn cycle_from(graph: &BTreeMap<String, BTreeSet<String>>, start: &str) -> Option<Vec<String>> {
        let mut path = vec![start.to_owned()];
        fn walk(g: &BTreeMap<String, BTreeSet<String>>, path: &mut Vec<String>, seen: &mut BTreeSet<String>) -> bool {
            let last = path.last().unwrap().clone();
            for next in g.get(&last).into_iter().flatten() {
                if *next == path[0] {
                    path.push(next.clone());
                    return true;
                }
                if seen.insert(next.clone()) {
                    path.push(next.clone());
                    if walk(g, path, seen) {
                        return true;
                    }
                    path.pop();
                }
            }
            false
        }
        walk(graph, &mut path, &mut BTreeSet::new()).then_some(path)
    }

    #[test]
    fn top_level_modules_import_each_other_without_a_cycle() {
        let graph = module_graph();
        assert!(graph["job"].contains("render"), "the scan sees imports: {graph:?}");
        for m in graph.keys() {
            if let Some(c) = cycle_from(&graph, m) {
                panic!("import cycle: {}", c.join(" -> "));
            }
        }
        // The layers below the job know nothing of scenes, jobs or passes.
        for (low, forbidden) in [
            ("field", &["scene", "job", "render", "streamlines", "topology", "integrate", "geometry"][..]),
            ("streamlines", &["scene", "job", "render", "geometry"][..]),
            ("render", &["scene", "job", "batch", "compare"][..]),
            ("gpu", &["scene", "job", "render", "field", "streamlines"][..]),
        ] {
            for f in forbidden {
                assert!(!graph[low].contains(*f), "{low} imports {f}");
            }
        }
    }

    #[test]
    fn the_cycle_check_finds_a_cycle() {
        let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        g.entry("a".into()).or_default().insert("b".into());
        g.entry("b".into()).or_default().insert("c".into());
        assert_eq!(cycle_from(&g, "a"), None);
        g.entry("c".into()).or_default().insert("a".into());
        assert_eq!(cycle_from(&g, "a").unwrap(), ["a", "b", "c", "a"]);
    }
}
