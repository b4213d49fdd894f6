//! Skeleton extraction on each shared surface (skipped when the shared data is absent).

use criterion::{Criterion, criterion_group, criterion_main};
use tubehex::extract::{ExtractOptions, extract_skeleton};
use tubehex::surface::{TriangleSurface, read_surface};

fn read_off(path: &str) -> Option<TriangleSurface> {
    let (surface, _) = read_surface(std::path::Path::new(path), &Default::default()).ok()?;
    Some(surface)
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
