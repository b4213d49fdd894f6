//! Benchmarks of the pipeline stages (`cargo bench`); results are recorded in README.md.
//!
//! - `coarse/tree_<edges>`: the coarse mesher (connections, frames, chunks, quality) on a
//!   generated bifurcating tree, reported as hexes per second.
//! - `refine/subdivide/<hexes>` and `refine/pad/<hexes>`: one level of 1→8 subdivision and one
//!   padding layer on the coarse mesh of a generated tree of ~100k hexes, reported as input
//!   hexes per second.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec3;
use std::hint::black_box;
use tubehex::Skeleton;
use tubehex::pipeline::{MeshOptions, Silent, mesh_skeleton};
use tubehex::refine::{PadOptions, pad, subdivide};

// The allocator the `tubehex` binary (CLI and service) runs with.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Whether a benchmark id can match the filter given on the command line
/// (`cargo bench --bench pipeline -- FILTER`): the setup of a benchmark (meshing its input
/// once to count hexes, ~100 s for the 10⁴-edge tree) is skipped when it cannot. Criterion
/// reads the filter as a regular expression; a plain substring is all this looks for.
fn wanted(id: &str) -> bool {
    let filter = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-') && a != "bench");
    filter.is_none_or(|f| id.contains(&f) || f.contains(id))
}

/// A bifurcating tree of `depth` levels whose branches have `edges_per_branch` edges about
/// one radius long; each level halves the length, shrinks the radius by 0.8 and turns the
/// two children ±35° about alternating axes.
pub fn generated_tree(depth: u32, edges_per_branch: usize) -> Skeleton {
    let mut s = Skeleton {
        positions: vec![DVec3::ZERO],
        radii: vec![1.0],
        edges: vec![],
    };
    // (start vertex, direction, radius, level)
    let mut stack = vec![(0u32, DVec3::Z, 1.0f64, 0u32)];
    while let Some((start, dir, r, level)) = stack.pop() {
        let mut prev = start;
        let origin = s.positions[start as usize];
        for k in 1..=edges_per_branch {
            s.positions.push(origin + dir * (r * 1.2 * k as f64));
            s.radii.push(r);
            let id = s.positions.len() as u32 - 1;
            s.edges.push([prev, id]);
            prev = id;
        }
        if level + 1 < depth {
            let side = if level % 2 == 0 { DVec3::X } else { DVec3::Y };
            let axis = dir.cross(side).normalize_or(DVec3::X);
            for sign in [1.0, -1.0] {
                let child = glam::DQuat::from_axis_angle(axis, sign * 35f64.to_radians()) * dir;
                stack.push((prev, child, r * 0.8, level + 1));
            }
        }
    }
    s
}

fn coarse(c: &mut Criterion) {
    let mut group = c.benchmark_group("coarse");
    group.sample_size(10);
    let mut opts = MeshOptions::COARSE;
    opts.resample = false; // the tree is generated at the target density
    for (depth, per_branch) in [(12u32, 25usize), (15, 31)] {
        let tree = generated_tree(depth, per_branch);
        if !wanted(&format!("coarse/tree/{}", tree.edges.len())) {
            continue;
        }
        let hexes = mesh_skeleton(&tree, &opts, &Silent)
            .map(|o| o.mesh.hexes.len())
            .unwrap_or(0);
        group.throughput(Throughput::Elements(hexes as u64));
        group.bench_with_input(
            BenchmarkId::new("tree", tree.edges.len()),
            &tree,
            |b, tree| {
                b.iter(|| {
                    black_box(mesh_skeleton(tree, &opts, &Silent).map(|o| o.mesh.hexes.len()))
                })
            },
        );
    }
    group.finish();
}

fn refine(c: &mut Criterion) {
    let mut group = c.benchmark_group("refine");
    group.sample_size(10);
    let mut opts = MeshOptions::COARSE;
    opts.resample = false;
    // 1023 branches of 25 edges: about 100k coarse hexes.
    let Ok(out) = mesh_skeleton(&generated_tree(10, 25), &opts, &Silent) else {
        return;
    };
    let mesh = out.mesh;
    let hexes = mesh.hexes.len();
    group.throughput(Throughput::Elements(hexes as u64));
    group.bench_with_input(BenchmarkId::new("subdivide", hexes), &mesh, |b, m| {
        b.iter(|| black_box(subdivide(m, 1).hexes.len()))
    });
    group.bench_with_input(BenchmarkId::new("pad", hexes), &mesh, |b, m| {
        b.iter(|| black_box(pad(m, &PadOptions::DEFAULT).0.hexes.len()))
    });
    group.finish();
}

/// The default pipeline (coarse → untangle → subdivide → pad → fit → optimize) on the
/// Table-1 skeletons when `../shared/data` is present, and on a generated tree of ~10⁴ edges.
fn full(c: &mut Criterion) {
    let mut group = c.benchmark_group("full");
    group.sample_size(10);
    let shared = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/skeletons");
    let mut inputs: Vec<(String, Skeleton)> = Vec::new();
    for name in ["dinopet.skel", "santa_edited.skel", "cactus.skel"] {
        match tubehex::skeleton::read_skeleton(&shared.join(name), &Default::default()) {
            Ok((s, _)) => inputs.push((name.to_string(), s)),
            Err(e) => eprintln!("skipping {name}: {e}"),
        }
    }
    let tree = generated_tree(9, 20);
    inputs.push((format!("tree_{}", tree.edges.len()), tree));
    for (name, s) in &inputs {
        if !wanted(&format!("full/default/{name}")) {
            continue;
        }
        // The first run counts the hexes and shows where the time goes.
        let hexes = match mesh_skeleton(s, &MeshOptions::DEFAULT, &Silent) {
            Ok(o) => {
                let stages: Vec<String> = (o.report.timings_ms.iter())
                    .map(|t| format!("{} {:.0}", t.stage, t.ms))
                    .collect();
                eprintln!(
                    "{name}: {} hexes; ms per stage: {}",
                    o.mesh.hexes.len(),
                    stages.join(", ")
                );
                o.mesh.hexes.len()
            }
            Err(e) => {
                eprintln!("{name}: {e}");
                0
            }
        };
        group.throughput(Throughput::Elements(hexes as u64));
        group.bench_with_input(BenchmarkId::new("default", name), s, |b, s| {
            b.iter(|| {
                black_box(
                    mesh_skeleton(s, &MeshOptions::DEFAULT, &Silent).map(|o| o.mesh.hexes.len()),
                )
            })
        });
    }
    group.finish();
}

/// Criterion, with the allocator tuned as the binary tunes it.
fn configured() -> Criterion {
    tubehex::allocator::reuse_freed_pages();
    Criterion::default()
}

criterion_group! {
    name = benches;
    config = configured();
    targets = coarse, full, refine
}
criterion_main!(benches);
