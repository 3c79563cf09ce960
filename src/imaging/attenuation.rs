//! Hounsfield units and x-ray attenuation (spec registration.md §2.2, book App. A): the
//! linear attenuation coefficient `μ = μ_water (1 + HU/1000)`, clamped at 0 (air and below
//! attenuate nothing), and the default HU of the tissue classes the phantoms are built from
//! (standard radiology values; the book gives none).

use super::volume::Volume;

/// μ of water (per mm) at about 60–70 keV (spec default 0.02 mm⁻¹).
pub const MU_WATER_PER_MM: f64 = 0.02;

/// The tissue classes of medrob's label volumes.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Hash,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Tissue {
    /// Outside the body.
    Air = 0,
    /// Lung parenchyma.
    Lung = 1,
    /// Fat.
    Fat = 2,
    /// Water.
    Water = 3,
    /// Soft tissue (muscle, organs).
    SoftTissue = 4,
    /// Brain.
    Brain = 5,
    /// Cancellous (spongy) bone.
    Cancellous = 6,
    /// Cortical bone.
    Cortical = 7,
    /// A metal fiducial or rod.
    Metal = 8,
    /// The treatment target (a tumour).
    Tumour = 9,
}

impl Tissue {
    /// Every class, in label order.
    pub const ALL: [Tissue; 10] = [
        Tissue::Air,
        Tissue::Lung,
        Tissue::Fat,
        Tissue::Water,
        Tissue::SoftTissue,
        Tissue::Brain,
        Tissue::Cancellous,
        Tissue::Cortical,
        Tissue::Metal,
        Tissue::Tumour,
    ];

    /// The class of a label value (unknown labels are soft tissue).
    pub fn from_label(label: u8) -> Tissue {
        Self::ALL
            .get(label as usize)
            .copied()
            .unwrap_or(Tissue::SoftTissue)
    }

    /// Default CT number (HU), spec §2.2: air −1000, lung −700, fat −100, water 0, soft
    /// tissue and brain +40, cancellous +400, cortical +1200, metal +3000; the tumour +60.
    pub fn hu(self) -> f32 {
        match self {
            Tissue::Air => -1000.0,
            Tissue::Lung => -700.0,
            Tissue::Fat => -100.0,
            Tissue::Water => 0.0,
            Tissue::SoftTissue | Tissue::Brain => 40.0,
            Tissue::Cancellous => 400.0,
            Tissue::Cortical => 1200.0,
            Tissue::Metal => 3000.0,
            Tissue::Tumour => 60.0,
        }
    }

    /// The MR-like twin's intensity (spec §2.2, a non-monotonic map of the same labels:
    /// cortical bone dark, unlike CT).
    pub fn mr(self) -> f32 {
        match self {
            Tissue::Air | Tissue::Metal => 0.0,
            Tissue::Fat => 250.0,
            Tissue::SoftTissue | Tissue::Water | Tissue::Lung => 180.0,
            Tissue::Cancellous => 120.0,
            Tissue::Cortical => 10.0,
            Tissue::Brain => 150.0,
            Tissue::Tumour => 200.0,
        }
    }
}

/// μ (per mm) of a CT number: `μ_water (1 + HU/1000)`, at least 0; NaN is 0.
pub fn mu_of_hu(hu: f32, mu_water_per_mm: f64) -> f32 {
    let mu = mu_water_per_mm * (1.0 + hu as f64 / 1000.0);
    if mu > 0.0 { mu as f32 } else { 0.0 }
}

/// The attenuation volume of a CT volume in HU.
pub fn attenuation(ct_hu: &Volume<f32>, mu_water_per_mm: f64) -> Volume<f32> {
    ct_hu.map(|hu| mu_of_hu(hu, mu_water_per_mm))
}

/// The CT volume (HU) of a label volume, by the default table.
pub fn ct_of_labels(labels: &Volume<u8>) -> Volume<f32> {
    labels.map(|l| Tissue::from_label(l).hu())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hu_map_is_water_at_zero_and_air_attenuates_nothing() {
        assert_eq!(mu_of_hu(0.0, MU_WATER_PER_MM), 0.02);
        assert_eq!(mu_of_hu(-1000.0, MU_WATER_PER_MM), 0.0);
        assert_eq!(mu_of_hu(-3000.0, MU_WATER_PER_MM), 0.0);
        assert_eq!(mu_of_hu(f32::NAN, MU_WATER_PER_MM), 0.0);
        assert!((mu_of_hu(1000.0, MU_WATER_PER_MM) - 0.04).abs() < 1e-9);
        for t in Tissue::ALL {
            assert_eq!(Tissue::from_label(t as u8), t);
        }
        assert!(Tissue::Cortical.hu() > Tissue::Cancellous.hu());
        assert!(Tissue::Cortical.mr() < Tissue::Cancellous.mr());
    }
}
