//! Time-integration benchmarks (issue 3): one simulated second of the full
//! nonlinear model at 300 r/min with dt = 1e-4 s and 1e-5 s, and a linear 1 s
//! unbalance response of the linear-support rotor at dt = 1e-5 s.
//! Run: `cargo bench --bench newmark`. Figures in docs/performance.md.

use criterion::{criterion_group, criterion_main, Criterion};
use rotortwin::model::{NodeIndex, Rotor, DOF_X, DOF_Y};
use rotortwin::solve::newmark::{Newmark, NewmarkOptions, NoForces, Start};
use rotortwin::solve::{Integrator, TimeOptions};
use std::hint::black_box;

fn rotor(sets: &[&str]) -> Rotor {
    Rotor::from_machine(&rotortwin::machine::bundled(sets).unwrap())
}

fn full_model(c: &mut Criterion) {
    let r = rotor(&[]);
    let mut g = c.benchmark_group("full nonlinear model, 1 simulated s at 300 r/min");
    g.sample_size(10);
    for (dt, integrator) in [
        (1e-4, Integrator::default()),
        (1e-4, Integrator::Reference),
        (1e-5, Integrator::default()),
        (1e-5, Integrator::Reference),
    ] {
        let o = TimeOptions {
            output_every: 10,
            probes: vec![
                NodeIndex::from_paper(19).unwrap(),
                NodeIndex::from_paper(2).unwrap(),
            ],
            integrator,
            ..TimeOptions::new(300.0, 1.0, dt)
        };
        let label = match integrator {
            Integrator::Reference => format!("dt = {dt:e} s, reference (full band model)"),
            Integrator::Fast(_) => format!("dt = {dt:e} s, fast (discrete modal, every mode)"),
        };
        g.bench_function(label, |b| b.iter(|| black_box(r.run_time_response(&o).unwrap())));
    }
    g.finish();
}

fn linear_unbalance(c: &mut Criterion) {
    let r = rotor(&[
        "bearings.support=linear",
        "gear.model=rigid-disk",
        "die.process_load=none",
    ]);
    let mats = r.assemble();
    let w = 300.0 * std::f64::consts::PI / 30.0;
    let mut d = mats.c.clone();
    d.axpy(w, &mats.g);
    let n = r.dofs.n();
    let gear = NodeIndex::from_paper(6).unwrap();
    let (gx, gy) = (r.dofs.node(gear, DOF_X), r.dofs.node(gear, DOF_Y));
    let fu = 113.0 * 2e-3 * w * w;
    let mut g = c.benchmark_group("linear rotor, unbalance, 1 simulated s");
    g.sample_size(10);
    g.bench_function("dt = 1e-5 s", |b| {
        b.iter(|| {
            let dt = 1e-5;
            let mut nm = Newmark::new(
                &mats.m,
                d.clone(),
                &mats.k,
                NoForces,
                NewmarkOptions {
                    dt_s: dt,
                    ..Default::default()
                },
            )
            .unwrap();
            let mut load = vec![0.0; n];
            let mut s = nm.initial_state(0.0, vec![0.0; n], vec![0.0; n], &load).unwrap();
            for k in 1..=100_000 {
                let t = k as f64 * dt;
                load[gx] = fu * (w * t).cos();
                load[gy] = fu * (w * t).sin();
                nm.step(&mut s, &load).unwrap();
            }
            black_box(s.u[0])
        })
    });
    // What `rotortwin simulate` runs for docs/validation/ross_timing.py: the
    // gear as a rigid disk with its unbalance (`gear.model = "unbalance"`),
    // the fast integrator, from rest, node 19 recorded at every step.
    let ru = rotor(&[
        "bearings.support=linear",
        "gear.model=unbalance",
        "die.process_load=none",
    ]);
    let o = TimeOptions {
        start: Start::Rest,
        probes: vec![NodeIndex::from_paper(19).unwrap()],
        ..TimeOptions::new(300.0, 1.0, 1e-5)
    };
    g.bench_function(
        "dt = 1e-5 s, fast, gear.model = unbalance, run_time_response",
        |b| b.iter(|| black_box(ru.run_time_response(&o).unwrap())),
    );
    g.finish();
}

/// A 20-point sweep of the bearing clearance, 1 simulated s each at
/// dt = 1e-4 s, in parallel over the cores as `rotortwin sweep` runs it.
fn sweep_20(c: &mut Criterion) {
    use rayon::prelude::*;
    let rotors: Vec<Rotor> = (0..20)
        .map(|i| {
            let v = 10.0 + 70.0 * i as f64 / 19.0;
            rotor(&[
                &format!("bearings.1.clearance_um={v}"),
                &format!("bearings.2.clearance_um={v}"),
            ])
        })
        .collect();
    let o = TimeOptions {
        probes: vec![NodeIndex::from_paper(19).unwrap()],
        ..TimeOptions::new(300.0, 1.0, 1e-4)
    };
    let mut g = c.benchmark_group("sweep");
    g.sample_size(10);
    g.bench_function("20 clearance values x 1 simulated s, all cores", |b| {
        b.iter(|| {
            let n: usize = rotors
                .par_iter()
                .map(|r| r.run_time_response(&o).unwrap().stats.steps)
                .sum();
            black_box(n)
        })
    });
    g.finish();
}

criterion_group!(newmark, full_model, linear_unbalance, sweep_20);
criterion_main!(newmark);
