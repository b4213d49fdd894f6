//! Benchmarks of the surface side (`cargo bench --bench surface`):
//!
//! - `surface/read/<file>`: reading and validating each shared surface
//!   (`../shared/data/surfaces`, skipped when absent), reported as triangles per second;
//! - `surface/target/build/<name>`: building the [`SurfaceTarget`] (BVH and pseudo-normals);
//! - `surface/target/project/<name>/<where>`: closest point + normal + sign for 10 000 points,
//!   `near` (surface points moved ±1 % of the bbox diagonal along their normal, as the boundary
//!   vertices of a mesh being fitted are) or `box` (uniform in the bbox), reported as queries
//!   per second; `-within` passes the 1.1 % bound to `project_within`, `-rayon` runs in parallel; `<name>` is `horse` when present and always `icosphere6` (81 920 triangles);
//! - `surface/distance/horse`: the report's distances between horse.off's default mesh (made
//!   once, before timing) and the surface ([`boundary_distance`]: the fixed samples and the
//!   refinement of the maxima), when the surface is present.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::DVec3;
use rayon::prelude::*;
use std::hint::black_box;
use std::path::Path;
use tubehex::fit::{SurfaceTarget, boundary_distance};
use tubehex::pipeline::{MeshOptions, Silent, mesh_surface};
use tubehex::surface::{SurfaceReadOptions, TriangleSurface, read_surface};

fn surfaces_dir() -> Option<std::path::PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/surfaces");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("skipped: {} is absent", dir.display());
        None
    }
}

/// A seeded uniform sequence in [0, 1) (xorshift64*).
fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        (s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn query_points(s: &TriangleSurface, near: bool, n: usize) -> Vec<DVec3> {
    let mut u = uniform(42);
    let d = s.bbox_diagonal();
    let target = SurfaceTarget::new(s).expect("a surface with triangles");
    if near {
        (0..n)
            .map(|_| {
                let t = s.triangles[(u() * s.triangles.len() as f64) as usize % s.triangles.len()];
                let [a, b, c] = t.map(|v| s.positions[v as usize]);
                let (x, y) = (u(), u());
                let (x, y) = if x + y > 1.0 {
                    (1.0 - x, 1.0 - y)
                } else {
                    (x, y)
                };
                let p = a + (b - a) * x + (c - a) * y;
                p + target.project(p).normal * (0.01 * d * (2.0 * u() - 1.0))
            })
            .collect()
    } else {
        let (lo, hi) = s.positions.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        (0..n)
            .map(|_| lo + (hi - lo) * DVec3::new(u(), u(), u()))
            .collect()
    }
}

fn bench(c: &mut Criterion) {
    let opts = SurfaceReadOptions::DEFAULT;
    let mut named: Vec<(String, TriangleSurface)> = Vec::new();
    let mut read = c.benchmark_group("surface/read");
    read.sample_size(10);
    if let Some(dir) = surfaces_dir() {
        for file in [
            "horse.off",
            "fertility.off",
            "santa.off",
            "vessel.off",
            "cactus.obj",
            "tree_filtered.off",
        ] {
            let path = dir.join(file);
            let Ok((s, _)) = read_surface(&path, &opts) else {
                eprintln!("skipped: {} does not load", path.display());
                continue;
            };
            read.throughput(Throughput::Elements(s.triangles.len() as u64));
            read.bench_function(BenchmarkId::from_parameter(file), |b| {
                b.iter(|| read_surface(black_box(&path), &opts).map(|r| r.0.triangles.len()))
            });
            if file == "horse.off" {
                named.push(("horse".into(), s));
            }
        }
    }
    read.finish();
    named.push((
        "icosphere6".into(),
        TriangleSurface::icosphere(DVec3::ZERO, 1.0, 6),
    ));

    let mut build = c.benchmark_group("surface/target/build");
    build.sample_size(10);
    for (name, s) in &named {
        build.throughput(Throughput::Elements(s.triangles.len() as u64));
        build.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| SurfaceTarget::new(black_box(s)).map(|t| t.triangle_count()))
        });
    }
    build.finish();

    let n = 10_000;
    let mut project = c.benchmark_group("surface/target/project");
    project.sample_size(20);
    project.throughput(Throughput::Elements(n as u64));
    for (name, s) in &named {
        let target = SurfaceTarget::new(s).expect("a surface with triangles");
        for (place, near) in [("near", true), ("box", false)] {
            let points = query_points(s, near, n);
            project.bench_function(BenchmarkId::new(name.as_str(), place), |b| {
                b.iter(|| {
                    points
                        .iter()
                        .map(|&p| target.project(p).signed_distance)
                        .sum::<f64>()
                })
            });
            if near {
                // With the bound a fitting loop knows (the points are within 1 % of the diagonal).
                let bound = 0.011 * s.bbox_diagonal();
                project.bench_function(BenchmarkId::new(format!("{name}-within"), place), |b| {
                    b.iter(|| {
                        points
                            .iter()
                            .filter_map(|&p| target.project_within(p, bound))
                            .map(|q| q.signed_distance)
                            .sum::<f64>()
                    })
                });
            }
            project.bench_function(BenchmarkId::new(format!("{name}-rayon"), place), |b| {
                b.iter(|| {
                    points
                        .par_iter()
                        .map(|&p| target.project(p).signed_distance)
                        .sum::<f64>()
                })
            });
        }
    }
    project.finish();

    let mut distance = c.benchmark_group("surface/distance");
    distance.sample_size(10);
    for (name, s) in named.iter().filter(|(name, _)| name == "horse") {
        let Ok(out) = mesh_surface(s, None, &MeshOptions::DEFAULT, &Silent) else {
            eprintln!("skipped: {name} does not mesh");
            continue;
        };
        distance.throughput(Throughput::Elements(out.mesh.boundary_quads.len() as u64));
        distance.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| boundary_distance(black_box(&out.mesh), s).hausdorff)
        });
    }
    distance.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
