//! The math crates build without the IPC engine (issue #11): none of `hmctr-plan`,
//! `hmctr-parts`, `hmctr-assist` reaches `shared_types` or iceoryx2 through its normal
//! dependencies, transitively, with its default features — what `cargo build -p <crate>`
//! compiles (`cargo tree -p <crate> -e normal | grep iceoryx2` finds nothing).
//!
//! Read from `cargo metadata` (no build). Its resolve graph unifies features over the whole
//! workspace (the sensor head turns on `hmctr-parts/ipc`, which brings `shared_types`), so
//! workspace members are followed by their manifests with the features actually requested;
//! registry packages by the resolve graph, which can only over-approximate.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::process::Command;

use serde_json::Value;

const MATH: [&str; 3] = ["hmctr-plan", "hmctr-parts", "hmctr-assist"];

fn is_ipc(name: &str) -> bool {
    name == "shared_types" || name == "iceoryx2" || name.starts_with("iceoryx2-")
}

struct Metadata {
    /// Package id → package.
    packages: HashMap<String, Value>,
    /// Package id → its resolved dependencies `(package id, normal?)`.
    resolve: HashMap<String, Vec<(String, bool)>>,
    members: BTreeSet<String>,
}

impl Metadata {
    fn read() -> Metadata {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../Cargo.toml");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.args(["metadata", "--format-version", "1", "--manifest-path", root]);
        // Only this machine's platform: the packages of others need not be downloaded.
        if let Some(host) = host_triple() {
            cmd.args(["--filter-platform", &host]);
        }
        let out = cmd.output().expect("cargo metadata runs");
        assert!(
            out.status.success(),
            "cargo metadata failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let meta: Value = serde_json::from_slice(&out.stdout).expect("cargo metadata JSON");
        let packages = meta["packages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| (p["id"].as_str().unwrap().to_owned(), p.clone()))
            .collect();
        let resolve = meta["resolve"]["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| {
                let deps = n["deps"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|d| {
                        let normal = d["dep_kinds"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .any(|k| k["kind"].is_null());
                        (d["pkg"].as_str().unwrap().to_owned(), normal)
                    })
                    .collect();
                (n["id"].as_str().unwrap().to_owned(), deps)
            })
            .collect();
        let members = meta["workspace_members"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m.as_str().unwrap().to_owned())
            .collect();
        Metadata {
            packages,
            resolve,
            members,
        }
    }

    fn name(&self, id: &str) -> &str {
        self.packages[id]["name"].as_str().unwrap()
    }

    fn member(&self, name: &str) -> String {
        self.members
            .iter()
            .find(|id| self.name(id) == name)
            .unwrap_or_else(|| panic!("{name} is not a workspace member"))
            .clone()
    }

    /// The names of every package `name` (a workspace member, with `features` on top of its
    /// defaults) needs to build, through normal dependencies.
    fn normal_closure(&self, name: &str, features: &[&str]) -> BTreeSet<String> {
        let start = self.member(name);
        // Package id → (features asked for, default features asked for).
        let mut asked: BTreeMap<String, (BTreeSet<String>, bool)> = BTreeMap::new();
        let mut work = vec![(
            start,
            features.iter().map(|f| f.to_string()).collect::<Vec<_>>(),
            true,
        )];
        while let Some((id, feats, default)) = work.pop() {
            let seen = asked.contains_key(&id);
            let entry = asked.entry(id.clone()).or_default();
            let before = entry.clone();
            entry.0.extend(feats);
            entry.1 |= default;
            if seen && *entry == before {
                continue;
            }
            let (feats, default) = entry.clone();
            let resolved = &self.resolve[&id];
            if !self.members.contains(&id) {
                // A registry package: every normal dependency cargo resolved for it.
                for (dep, normal) in resolved {
                    if *normal {
                        work.push((dep.clone(), vec![], true));
                    }
                }
                continue;
            }
            let pkg = &self.packages[&id];
            let (enabled_deps, dep_feats) = enabled(pkg, &feats, default);
            for d in pkg["dependencies"].as_array().unwrap() {
                let dep_name = d["name"].as_str().unwrap();
                if !d["kind"].is_null() {
                    continue; // dev or build
                }
                let key = d["rename"].as_str().unwrap_or(dep_name);
                if d["optional"].as_bool().unwrap() && !enabled_deps.contains(key) {
                    continue;
                }
                // Not in the resolve graph: a dependency of another platform.
                let Some((dep_id, _)) = resolved
                    .iter()
                    .find(|(dep, normal)| *normal && self.name(dep) == dep_name)
                else {
                    continue;
                };
                let mut want: Vec<String> = d["features"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|f| f.as_str().unwrap().to_owned())
                    .collect();
                want.extend(dep_feats.get(key).cloned().unwrap_or_default());
                let uses_default = d["uses_default_features"].as_bool().unwrap();
                work.push((dep_id.clone(), want, uses_default));
            }
        }
        asked.keys().map(|id| self.name(id).to_owned()).collect()
    }
}

/// A workspace member's features turned on by `feats` (and `default`): the optional
/// dependencies they enable and the features they ask of dependencies, by dependency key.
fn enabled(
    pkg: &Value,
    feats: &BTreeSet<String>,
    default: bool,
) -> (BTreeSet<String>, HashMap<String, Vec<String>>) {
    let table = pkg["features"].as_object().unwrap();
    let mut on: BTreeSet<String> = BTreeSet::new();
    let mut todo: Vec<String> = feats.iter().cloned().collect();
    if default && table.contains_key("default") {
        todo.push("default".into());
    }
    let mut deps = BTreeSet::new();
    let mut weak: Vec<(String, String)> = Vec::new();
    let mut dep_feats: HashMap<String, Vec<String>> = HashMap::new();
    while let Some(f) = todo.pop() {
        if !on.insert(f.clone()) {
            continue;
        }
        if let Some(dep) = f.strip_prefix("dep:") {
            deps.insert(dep.to_owned());
        } else if let Some((dep, feat)) = f.split_once('/') {
            match dep.strip_suffix('?') {
                Some(dep) => weak.push((dep.to_owned(), feat.to_owned())),
                None => {
                    deps.insert(dep.to_owned());
                    dep_feats
                        .entry(dep.to_owned())
                        .or_default()
                        .push(feat.to_owned());
                }
            }
        } else if let Some(items) = table.get(&f) {
            todo.extend(
                items
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|i| i.as_str().unwrap().to_owned()),
            );
        } else {
            // An optional dependency's implicit feature.
            deps.insert(f);
        }
    }
    for (dep, feat) in weak {
        if deps.contains(&dep) {
            dep_feats.entry(dep).or_default().push(feat);
        }
    }
    (deps, dep_feats)
}

fn host_triple() -> Option<String> {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let out = Command::new(rustc).arg("-vV").output().ok()?;
    String::from_utf8(out.stdout)
        .ok()?
        .lines()
        .find_map(|l| l.strip_prefix("host: ").map(str::to_owned))
}

#[test]
fn math_crates_build_without_iceoryx2() {
    let meta = Metadata::read();
    for name in MATH {
        let deps = meta.normal_closure(name, &[]);
        let ipc: Vec<_> = deps.iter().filter(|d| is_ipc(d)).collect();
        assert!(
            ipc.is_empty(),
            "{name} reaches {ipc:?} through its normal dependencies: \
             the math crates use hmctr-domain, not shared_types"
        );
        assert!(deps.contains("hmctr-domain"), "{name}: {deps:?}");
    }
    assert!(
        !meta
            .normal_closure("hmctr-domain", &[])
            .iter()
            .any(|d| is_ipc(d)),
        "hmctr-domain must stay free of the IPC engine"
    );
}

/// The walk sees iceoryx2 where it is: through `shared_types`, and through `hmctr-parts`
/// with its `ipc` feature (what the sensor head turns on).
#[test]
fn the_check_finds_iceoryx2_where_it_is() {
    let meta = Metadata::read();
    for (name, features) in [
        ("shared_types", &[][..]),
        ("hmctr-sensor-head", &[][..]),
        ("hmctr-parts", &["ipc"][..]),
    ] {
        let deps = meta.normal_closure(name, features);
        assert!(deps.contains("iceoryx2"), "{name} {features:?}: {deps:?}");
    }
}
