//! The scripted truth of a session: each capture's time, drift state,
//! speed and fault, from the scenario and its seed.

use super::{Rng, Scenario, Truth};
use std::collections::BTreeMap;

/// The scripted truth of every capture: its time, the drift courses (every
/// bearing's, of `bearings`, when the scenario scripts one apart), the
/// speed (sequential from the seed) and whether the sensor is faulty.
///
/// The speed wanders about its nominal value as a mill's speed follows its
/// load: an Ornstein-Uhlenbeck process in plant time, of standard
/// deviation `wander_rpm` and correlation time `wander_hours`, drawn
/// exactly at each capture's time (d' = a d + sigma sqrt(1 - a^2) N, a =
/// exp(-dt / tau)) and kept within 3 %. Captures close in time see nearly
/// the same speed, captures many correlation times apart independent
/// ones, whatever the schedule.
pub(super) fn scripted_truth(sc: &Scenario, bearings: &[String]) -> Vec<Truth> {
    let ss = &sc.session;
    let n = ss.captures;
    let mut rng = Rng::new(sc.seed);
    let mut jitter = Rng::new(sc.seed.wrapping_add(0x6a09_e667_f3bc_c908));
    let capture_ns = ((ss.capture_samples + ss.block_samples) as f64 / ss.fs_hz * 1e9) as i64;
    let mut last_t: Option<i64> = None;
    let (rpm, sd) = (sc.speed.rpm, sc.speed.wander_rpm);
    let tau_ns = sc.speed.wander_hours * 3600e9;
    let mut deviation = sd * rng.normal();
    let mut truth = Vec::with_capacity(n);
    for k in 0..n {
        let frac = k as f64 / (n - 1) as f64;
        let fault = sc.fault.kind != "none" && frac >= sc.fault.start && frac <= sc.fault.end;
        let common = sc.drift.clearance_um.at(frac);
        let each: BTreeMap<String, f64> = if sc.drift.bearing_clearance_um.is_empty() {
            BTreeMap::new()
        } else {
            let own = |b: &String| {
                sc.drift
                    .bearing_clearance_um
                    .get(b)
                    .map_or(common, |c| c.at(frac))
            };
            bearings.iter().map(|b| (b.clone(), own(b))).collect()
        };
        // The combined clearance is the largest bearing's, as the twin's
        // `estimates.clearance_um` is.
        let clearance_um = each.values().copied().reduce(f64::max).unwrap_or(common);
        let shift = if ss.capture_jitter > 0.0 {
            (2.0 * jitter.uniform() - 1.0) * ss.capture_jitter
        } else {
            0.0
        };
        let mut t_ns = ss.start_ns + ((k as f64 + shift) * ss.capture_interval_s * 1e9) as i64;
        if let Some(l) = last_t {
            t_ns = t_ns.max(l + capture_ns);
            let a = (-((t_ns - l) as f64) / tau_ns).exp();
            deviation = a * deviation + sd * (1.0 - a * a).sqrt() * rng.normal();
        }
        last_t = Some(t_ns);
        let speed = (rpm + deviation).clamp(0.97 * rpm, 1.03 * rpm);
        truth.push(Truth {
            t_ns,
            clearance_um,
            bearing_clearance_um: each,
            eccentricity_m: sc.drift.eccentricity_m.at(frac),
            speed_rpm: speed,
            fault,
        });
    }
    truth
}
