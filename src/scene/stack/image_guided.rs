//! `[task.image_guided]` → the mode-2 corrector ([`crate::control::image_guided`]): the
//! imager it reads, the fiducials, when it corrects.

use crate::bounds::fmt_num;
use crate::control::image_guided::ImageGuided;
use crate::scene::Problem;
use crate::scene::check::Checker;
use crate::scene::keypath::KeyPath;
use crate::scene::schema::ImageGuidedSection;
use crate::sensors::SensorKind;

use super::{StackInputs, sensor_of};

/// The mode-2 corrector of a task's `[task.image_guided]` table at `at`; None, with the
/// problems, when it cannot run.
pub(super) fn image_guided(
    c: &mut Checker,
    at: &KeyPath,
    g: &ImageGuidedSection,
    inputs: &StackInputs<'_>,
) -> Option<ImageGuided> {
    let imager = sensor_of(
        c,
        at.key("imager"),
        g.imager.as_deref(),
        inputs,
        |k| matches!(k, SensorKind::Xray(_)),
        ("an", "imager"),
    );
    let mut ok = c.positive_max(at.key("threshold_mm"), g.threshold_mm, 1e3, "mm")
        & c.positive_max(at.key("threshold_deg"), g.threshold_deg, 180.0, "deg")
        & c.positive_max(at.key("stop_mm"), g.stop_mm, 1e3, "mm");
    if ok && g.stop_mm < g.threshold_mm {
        c.problems.push(Problem::num(
            at.key("stop_mm"),
            g.stop_mm,
            format!(
                "is below threshold_mm = {}: the plan would halt before it is ever corrected",
                fmt_num(g.threshold_mm)
            ),
        ));
        ok = false;
    }
    let imager = imager?;
    if let SensorKind::Xray(x) = &inputs.sensors[imager.index()].kind
        && x.four_d_ct.is_some()
    {
        c.problems.push(Problem::at(
            at.key("imager"),
            format!("\"{}\"", inputs.sensors[imager.index()].id),
            "is marker-less (four_d_ct): image guidance registers the fiducials, and it locates none",
        ));
        return None;
    }
    Some(ImageGuided {
        imager,
        threshold_m: g.threshold_mm * 1e-3,
        threshold_rad: g.threshold_deg.to_radians(),
        stop_m: g.stop_mm * 1e-3,
        correct_rotation: g.rotation,
    })
    .filter(|_| ok)
}
