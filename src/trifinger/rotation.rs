//! The rotation group C3 of the arena: the scene turned about the vertical axis by multiples
//! of -120 degrees, which carries each finger onto the next one's place (TRIFINGER.md section 6).
//! How a rotation acts on an observation is the symmetry module's business; this is the group.

use serde::{Deserialize, Serialize};

/// An element of the rotation group C3: the scene rotated by -120 degrees times `k`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Rotation(u8);

impl Rotation {
    /// No rotation (the raw data).
    pub const IDENTITY: Rotation = Rotation(0);
    /// Rotation by -120 degrees.
    pub const MINUS_120: Rotation = Rotation(1);
    /// Rotation by -240 degrees (= +120).
    pub const MINUS_240: Rotation = Rotation(2);
    /// All three, in the order of an augmented dataset: raw, -120, -240.
    pub const ALL: [Rotation; 3] = [Self::IDENTITY, Self::MINUS_120, Self::MINUS_240];

    /// The rotation by -120 degrees times `k` (any integer, taken mod 3).
    pub fn new(k: i64) -> Self {
        Rotation(k.rem_euclid(3) as u8)
    }

    /// `k` in 0..3.
    pub fn k(self) -> usize {
        usize::from(self.0)
    }

    /// The rotation angle about z (rad): 0, -2 pi / 3, -4 pi / 3.
    pub fn angle_rad(self) -> f64 {
        -2.0 * std::f64::consts::PI / 3.0 * f64::from(self.0)
    }

    /// Applying `self` after `other`.
    pub fn compose(self, other: Rotation) -> Rotation {
        Rotation((self.0 + other.0) % 3)
    }

    /// The rotation that undoes this one.
    pub fn inverse(self) -> Rotation {
        Rotation((3 - self.0) % 3)
    }

    /// Label used in files and the UI: `raw`, `-120`, `-240`.
    pub fn label(self) -> &'static str {
        match self.0 {
            0 => "raw",
            1 => "-120",
            _ => "-240",
        }
    }
}
