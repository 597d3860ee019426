//! Sensor-fault rules: a window the sensor cannot have measured properly.
//! A faulty sensor raises the sensor alarm and suppresses the machine
//! alarms (its values mean nothing about the machine). No data at all is
//! judged in time, by [`AssetTwin::on_time`](super::AssetTwin::on_time).

use super::asset::TwinWindow;
use super::settings::TwinSettings;

/// The fault a window shows, the first that applies of: a dead x axis, a
/// dead y axis (RMS below `dead_axis_rms_m_per_s2`), saturation (a sample
/// at or beyond `saturation_m_per_s2`), packet loss (lost over lost and
/// received above `max_loss_ratio`).
pub fn window_fault(cfg: &TwinSettings, w: &TwinWindow<'_>) -> Option<&'static str> {
    let saturated =
        w.x.samples
            .iter()
            .chain(w.y.samples)
            .any(|v| v.abs() >= cfg.saturation_m_per_s2);
    let (lost, received) = (w.lost_blocks as f64, w.received_blocks as f64);
    let loss = lost / (lost + received).max(1.0);
    if w.x.rms_m_per_s2 < cfg.dead_axis_rms_m_per_s2 {
        Some("dead_axis_x")
    } else if w.y.rms_m_per_s2 < cfg.dead_axis_rms_m_per_s2 {
        Some("dead_axis_y")
    } else if saturated {
        Some("saturation")
    } else if loss > cfg.max_loss_ratio {
        Some("packet_loss")
    } else {
        None
    }
}
