//! esd-corrupt: the robustness protocol's 13 common corruptions at severities 1..=5 (ImageNet-C,
//! the size-independent `imagecorruptions` variant): names, grouping, parsing, and `corrupt`.
//! A crate of its own beside esd-core (neither uses the other), so that an edit to a metric does
//! not compile the corruptions again (docs/design.md#crates).
//!
//! Every corruption reads a uint8 RGB image, works in [0, 1] and writes uint8 by truncation
//! (`np.uint8(np.clip(x, 0, 1) * 255)`). Random draws come from ChaCha8 seeded with the caller's
//! `u64`, independently per pixel and per channel, so a (image, corruption, severity, seed)
//! always gives the same output.

mod blur;
mod buf;
mod digital;
mod filter;
mod noise;
mod weather;

use std::fmt;
use std::str::FromStr;

use image::RgbImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use strum::VariantArray as _;

pub use blur::{
    Kernel, MotionKernel, MotionTap, disk_kernel, motion_kernel, numpy_arange, zoom_factors,
};
pub use digital::{ElasticParams, elastic_with_params, jpeg_with_quality};
pub use weather::plasma_fractal;

use buf::Buf;

/// Why a corruption or severity specification was rejected: a usage error (the binary turns it
/// into one of bad arguments, exit 2).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Error {
    #[error("unknown corruption `{name}`; valid: all, {valid}")]
    UnknownCorruption { name: String, valid: String },
    #[error(
        "invalid severity `{given}`: severities are integers 1..=5, given as `3`, `1-5` or `1,3,5`"
    )]
    InvalidSeverity { given: String },
    #[error("empty {what} list")]
    EmptyList { what: &'static str },
}

/// One of the 13 corruptions, in the paper's column order (`Corruption::VARIANTS`); named by
/// the protocol's snake_case names (`gaussian_noise`).
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Hash,
    serde::Serialize,
    serde::Deserialize,
    strum::VariantArray,
    strum::IntoStaticStr,
    strum::Display,
)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum Corruption {
    GaussianNoise,
    ShotNoise,
    ImpulseNoise,
    SpeckleNoise,
    DefocusBlur,
    MotionBlur,
    ZoomBlur,
    Fog,
    Brightness,
    Contrast,
    ElasticTransform,
    Pixelate,
    JpegCompression,
}

/// The paper's column groups.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Hash,
    serde::Serialize,
    serde::Deserialize,
    strum::VariantArray,
    strum::IntoStaticStr,
    strum::Display,
)]
#[serde(rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum Group {
    Noise,
    Blur,
    Weather,
    Digital,
}

impl Group {
    /// Lower-case name, e.g. `"noise"`.
    pub fn name(self) -> &'static str {
        self.into()
    }
}

impl Corruption {
    /// The protocol's snake_case name, e.g. `"gaussian_noise"`.
    pub fn name(self) -> &'static str {
        self.into()
    }

    /// The paper's grouping (speckle noise sits under Blur there).
    pub fn group(self) -> Group {
        use Corruption::*;
        match self {
            GaussianNoise | ShotNoise | ImpulseNoise => Group::Noise,
            SpeckleNoise | DefocusBlur | MotionBlur | ZoomBlur => Group::Blur,
            Fog | Brightness => Group::Weather,
            Contrast | ElasticTransform | Pixelate | JpegCompression => Group::Digital,
        }
    }

    /// Whether the output depends on the seed.
    pub fn is_random(self) -> bool {
        use Corruption::*;
        matches!(
            self,
            GaussianNoise
                | ShotNoise
                | ImpulseNoise
                | SpeckleNoise
                | MotionBlur
                | Fog
                | ElasticTransform
        )
    }
}

fn valid_names() -> String {
    let names: Vec<&str> = Corruption::VARIANTS.iter().map(|c| c.name()).collect();
    names.join(", ")
}

impl FromStr for Corruption {
    type Err = Error;

    /// Accepts the snake_case names (surrounding whitespace and case ignored).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let key = s.trim().to_ascii_lowercase();
        Corruption::VARIANTS
            .iter()
            .copied()
            .find(|c| c.name() == key)
            .ok_or_else(|| Error::UnknownCorruption {
                name: s.trim().to_string(),
                valid: valid_names(),
            })
    }
}

/// A severity level, 1 (mildest) to 5.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(try_from = "u8", into = "u8")]
pub struct Severity(u8);

impl Severity {
    pub const MIN: u8 = 1;
    pub const MAX: u8 = 5;
    pub const ALL: [Severity; 5] = [
        Severity(1),
        Severity(2),
        Severity(3),
        Severity(4),
        Severity(5),
    ];

    /// `Ok` for 1..=5.
    pub fn new(level: u8) -> Result<Self, Error> {
        if (Self::MIN..=Self::MAX).contains(&level) {
            Ok(Severity(level))
        } else {
            Err(Error::InvalidSeverity {
                given: level.to_string(),
            })
        }
    }

    /// The level, 1..=5.
    pub fn get(self) -> u8 {
        self.0
    }

    /// The level as a 0-based index into per-severity parameter tables.
    pub(crate) fn index(self) -> usize {
        usize::from(self.0 - 1)
    }
}

impl TryFrom<u8> for Severity {
    type Error = Error;
    fn try_from(level: u8) -> Result<Self, Self::Error> {
        Severity::new(level)
    }
}

impl From<Severity> for u8 {
    fn from(s: Severity) -> u8 {
        s.0
    }
}

impl fmt::Display for Severity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl FromStr for Severity {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        t.parse::<u8>()
            .ok()
            .and_then(|v| Severity::new(v).ok())
            .ok_or_else(|| Error::InvalidSeverity {
                given: t.to_string(),
            })
    }
}

/// `"all"` or a comma-separated list of names (whitespace and case ignored; `all` may also
/// appear as an item). Duplicates are dropped, first occurrence kept.
pub fn parse_list(s: &str) -> Result<Vec<Corruption>, Error> {
    let mut out: Vec<Corruption> = Vec::new();
    for item in s.split(',').map(str::trim).filter(|t| !t.is_empty()) {
        let found: Vec<Corruption> = if item.eq_ignore_ascii_case("all") {
            Corruption::VARIANTS.to_vec()
        } else {
            vec![item.parse()?]
        };
        for c in found {
            if !out.contains(&c) {
                out.push(c);
            }
        }
    }
    if out.is_empty() {
        return Err(Error::EmptyList { what: "corruption" });
    }
    Ok(out)
}

/// `"3"`, `"1-5"`, `"1,3,5"` or mixes such as `"1-2,5"`; returned ascending, without duplicates.
pub fn parse_severities(s: &str) -> Result<Vec<Severity>, Error> {
    let mut levels: Vec<Severity> = Vec::new();
    for item in s.split(',').map(str::trim).filter(|t| !t.is_empty()) {
        let bad = || Error::InvalidSeverity {
            given: item.to_string(),
        };
        match item.split_once('-') {
            Some((a, b)) => {
                let (a, b): (Severity, Severity) =
                    (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
                if a > b {
                    return Err(bad());
                }
                levels.extend((a.get()..=b.get()).map(Severity));
            }
            None => levels.push(item.parse().map_err(|_| bad())?),
        }
    }
    if levels.is_empty() {
        return Err(Error::EmptyList { what: "severity" });
    }
    levels.sort();
    levels.dedup();
    Ok(levels)
}

/// Applies `corruption` at `severity`. Deterministic in `seed`; never panics on any size
/// (an empty image is returned unchanged).
pub fn corrupt(
    image: &RgbImage,
    corruption: Corruption,
    severity: Severity,
    seed: u64,
) -> RgbImage {
    if image.width() == 0 || image.height() == 0 {
        return image.clone();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rng = &mut rng;
    let s = severity;
    let x = || Buf::from_rgb(image);
    use Corruption::*;
    match corruption {
        GaussianNoise => in_place(image, |x| noise::gaussian(x, s, rng)),
        ShotNoise => noise::shot(image, s, rng).to_rgb(),
        ImpulseNoise => in_place(image, |x| noise::impulse(x, s, rng)),
        SpeckleNoise => in_place(image, |x| noise::speckle(x, s, rng)),
        DefocusBlur => blur::defocus(&x(), s).to_rgb(),
        MotionBlur => blur::motion(&x(), s, rng).to_rgb(),
        ZoomBlur => blur::zoom(&x(), s).to_rgb(),
        Fog => in_place(image, |x| weather::fog(x, s, rng)),
        Brightness => in_place(image, |x| weather::brightness(x, s)),
        Contrast => in_place(image, |x| digital::contrast(x, s)),
        ElasticTransform => digital::elastic_for_severity(&x(), s, rng).to_rgb(),
        Pixelate => digital::pixelate(image, s),
        JpegCompression => digital::jpeg(image, s),
    }
}

fn in_place(image: &RgbImage, f: impl FnOnce(&mut Buf)) -> RgbImage {
    let mut x = Buf::from_rgb(image);
    f(&mut x);
    x.to_rgb()
}
