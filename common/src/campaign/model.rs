//! `[world]` and `[body]`: the environments and the robot of a campaign beyond the
//! paper's (issue 19), as written and as the [`Model`] every job of the campaign shares.
//! Left out, they are the paper's: its four start positions, two contralateral sensors.

use serde::Deserialize;

use super::{CampaignError, CampaignFile, Ctx};
use crate::error::SpecError;
use crate::general::{self, Model, Synapse, MAX_ENVIRONMENTS, MAX_SENSORS, MIN_SENSORS};
use crate::sim::{SimParams, State};

/// `[world]`: the environments (default: the paper's four, model.md §1). Either a
/// `ring` or a list of `starts`.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSection {
    /// `K` start positions on a ring about the light.
    pub ring: Option<RingSection>,
    /// Start states, one per environment.
    pub starts: Option<Vec<StartSection>>,
}

/// `[world] ring = { count, radius, first_angle, heading }`: environment `k` (0-based)
/// at angle `first_angle + 2πk/count` radians from +x, `radius` from the light.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RingSection {
    /// Environments `K` (1..=15).
    pub count: usize,
    /// Distance from the light (the paper's: 4).
    pub radius: f64,
    /// Angle of the first start, radians (default 0).
    pub first_angle: Option<f64>,
    /// Every start's heading, radians (default 0: facing +x, as the paper's).
    pub heading: Option<f64>,
}

/// One start state of `[world] starts`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSection {
    /// Position, x.
    pub x: f64,
    /// Position, y.
    pub y: f64,
    /// Heading, radians (default 0).
    pub heading: Option<f64>,
}

/// `[body]`: the robot's sensors and their wiring (default: the paper's two,
/// contralateral).
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySection {
    /// Sensors per body, 2 to 4 (default 2).
    pub sensors: Option<usize>,
    /// `"contralateral"` (two sensors: the paper's), `"full"` (every sensor to both
    /// motors, motor 1's synapses first), or a list of `{ sensor, motor }` (1-based), the
    /// order of a policy's weights.
    pub wiring: Option<WiringSection>,
}

/// How `[body] wiring` is written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum WiringSection {
    /// A named wiring.
    Named(String),
    /// The synapses, in order.
    List(Vec<SynapseSection>),
}

/// One synapse of `[body] wiring`, 1-based.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynapseSection {
    /// The sensor, 1..=sensors.
    pub sensor: usize,
    /// The motor, 1 or 2.
    pub motor: usize,
}

/// The model of `[world]` and `[body]` (the paper's where they are left out).
pub(super) fn model(
    file: &CampaignFile,
    params: &SimParams,
    cx: &Ctx,
) -> Result<Model, CampaignError> {
    let mut m = Model::paper(params);
    if let Some(w) = &file.world {
        m.starts = match (&w.ring, &w.starts) {
            (Some(_), Some(_)) => {
                return Err(cx.err(
                    Some("world"),
                    "starts",
                    "give either a ring or a list of starts, not both",
                ))
            }
            (None, None) => return Err(cx.err(None, "world", "needs a ring or a list of starts")),
            (Some(r), None) => {
                let finite = |v: f64| v.is_finite();
                if r.count == 0 || r.count > MAX_ENVIRONMENTS {
                    return Err(cx.err(
                        Some("world"),
                        "ring",
                        format!(
                            "count must be between 1 and {MAX_ENVIRONMENTS}, got {}",
                            r.count
                        ),
                    ));
                }
                if !(finite(r.radius) && r.radius > 0.0) {
                    return Err(cx.err(
                        Some("world"),
                        "ring",
                        format!("radius must be a finite number > 0, got {}", r.radius),
                    ));
                }
                let (first, heading) = (r.first_angle.unwrap_or(0.0), r.heading.unwrap_or(0.0));
                if !(finite(first) && finite(heading)) {
                    return Err(cx.err(
                        Some("world"),
                        "ring",
                        "first_angle and heading must be finite numbers (radians)",
                    ));
                }
                general::ring(r.count, r.radius, first, heading)
            }
            (None, Some(list)) => list
                .iter()
                .map(|st| State {
                    x: st.x,
                    y: st.y,
                    a: st.heading.unwrap_or(0.0),
                })
                .collect(),
        };
    }
    if let Some(b) = &file.body {
        m.sensors = b.sensors.unwrap_or(2);
        if !(MIN_SENSORS..=MAX_SENSORS).contains(&m.sensors) {
            return Err(cx.err(
                Some("body"),
                "sensors",
                format!(
                    "must be between {MIN_SENSORS} and {MAX_SENSORS}, got {}",
                    m.sensors
                ),
            ));
        }
        m.wiring = match &b.wiring {
            None if m.sensors == 2 => general::CONTRALATERAL.to_vec(),
            None => return Err(cx.err(None, "body", format!("needs a wiring for {} sensors: \"full\" or a list of {{ sensor, motor }}", m.sensors))),
            Some(WiringSection::Named(n)) if n == "contralateral" => {
                if m.sensors != 2 {
                    return Err(cx.err(Some("body"), "wiring", "\"contralateral\" wires two sensors; use \"full\" or a list of { sensor, motor }"));
                }
                general::CONTRALATERAL.to_vec()
            }
            Some(WiringSection::Named(n)) if n == "full" => general::full_wiring(m.sensors),
            Some(WiringSection::Named(n)) => return Err(cx.err(Some("body"), "wiring", format!("unknown wiring '{n}': \"contralateral\", \"full\" or a list of {{ sensor, motor }}"))),
            Some(WiringSection::List(list)) => {
                let mut w = Vec::new();
                for (i, syn) in list.iter().enumerate() {
                    if syn.sensor == 0 || syn.sensor > m.sensors || !(1..=2).contains(&syn.motor) {
                        return Err(cx.err(Some("body"), "wiring", format!("synapse {} joins sensor {} to motor {}: sensors are 1..={}, motors 1 and 2", i + 1, syn.sensor, syn.motor, m.sensors)));
                    }
                    w.push(Synapse { sensor: (syn.sensor - 1) as u8, motor: (syn.motor - 1) as u8 });
                }
                w
            }
        };
    }
    m.validate().map_err(|e| match e {
        SpecError::Invalid { name, reason } if name == "environments" => {
            cx.err(None, "world", reason)
        }
        other => cx.err(None, "body", other.to_string()),
    })?;
    Ok(m)
}
