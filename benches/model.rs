//! Benchmarks of the model foundation: assembly, statics and modal analysis
//! on the bundled SZLH420 rotor. Figures go in docs/performance.md.
//! Run: `cargo bench --bench model`.

use criterion::{criterion_group, criterion_main, Criterion};
use rotortwin::model::Rotor;
use rotortwin::solve::modal::ModalOptions;
use std::hint::black_box;

fn rotor(sets: &[&str]) -> Rotor {
    Rotor::from_machine(&rotortwin::machine::bundled(sets).unwrap())
}

fn benches(c: &mut Criterion) {
    let hertz = rotor(&[]);
    let linear = rotor(&["bearings.support=linear"]);
    let paper = rotor(&["damping.profile=paper"]);
    c.bench_function("assemble M K C G (88 DOF, band 9)", |b| {
        b.iter(|| black_box(hertz.assemble()))
    });
    let mats = linear.assemble();
    let load = linear.gravity_load();
    c.bench_function("band LU factor + solve (88 DOF)", |b| {
        b.iter(|| {
            let mut u = load.clone();
            mats.k.lu().unwrap().solve_in_place(&mut u).unwrap();
            black_box(u)
        })
    });
    c.bench_function("static, Hertz + pedestal Newton", |b| {
        b.iter(|| black_box(hertz.run_static().unwrap()))
    });
    let opts = ModalOptions {
        count: 12,
        ..Default::default()
    };
    c.bench_function("modes at 300 r/min, linear supports", |b| {
        b.iter(|| black_box(linear.run_modal(300.0, opts).unwrap()))
    });
    c.bench_function("modes at 300 r/min, hertz-pedestal", |b| {
        b.iter(|| black_box(hertz.run_modal(300.0, opts).unwrap()))
    });
    c.bench_function("modes at 300 r/min, paper damping", |b| {
        b.iter(|| black_box(paper.run_modal(300.0, opts).unwrap()))
    });
}

criterion_group! {
    name = model;
    config = Criterion::default().sample_size(20);
    targets = benches
}
criterion_main!(model);
