//! Skeleton extraction on each shared surface (skipped when the shared data is absent).

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use tubehex::extract::{ExtractOptions, extract_skeleton};
use tubehex::surface::TriangleSurface;

/// A minimal OFF reader (the shared OFF surfaces hold triangles only).
fn read_off(path: &str) -> Option<TriangleSurface> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut tokens = text
        .lines()
        .map(|l| l.split('#').next().unwrap_or(""))
        .flat_map(str::split_whitespace)
        .skip(1);
    let mut next = || tokens.next()?.parse::<f64>().ok();
    let (nv, nf) = (next()? as usize, next()? as usize);
    next()?;
    let mut s = TriangleSurface::default();
    for _ in 0..nv {
        s.positions.push(DVec3::new(next()?, next()?, next()?));
    }
    for _ in 0..nf {
        let k = next()? as usize;
        let ids: Vec<u32> = (0..k).filter_map(|_| next().map(|x| x as u32)).collect();
        for i in 1..k.saturating_sub(1) {
            s.triangles.push([ids[0], ids[i], ids[i + 1]]);
        }
    }
    Some(s)
}

fn bench(c: &mut Criterion) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/surfaces");
    let mut group = c.benchmark_group("extract");
    group.sample_size(10);
    for name in ["horse", "fertility", "santa", "vessel"] {
        let Some(surface) = read_off(&format!("{dir}/{name}.off")) else {
            eprintln!("skipping {name}: {dir} is absent");
            continue;
        };
        group.bench_function(name, |b| {
            b.iter(|| extract_skeleton(&surface, &ExtractOptions::DEFAULT))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
