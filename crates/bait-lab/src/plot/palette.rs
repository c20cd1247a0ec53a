//! Colours: the Okabe–Ito colour-blind-safe palette, one fixed colour per known controller so
//! that a controller looks the same in every figure.

use std::fmt;

/// An sRGB colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Colour(pub u8, pub u8, pub u8);

impl Colour {
    /// White.
    pub const WHITE: Colour = Colour(0xff, 0xff, 0xff);
    /// Black.
    pub const BLACK: Colour = Colour(0, 0, 0);
    /// Text.
    pub const TEXT: Colour = Colour(0x22, 0x22, 0x22);
    /// Axis lines and ticks.
    pub const AXIS: Colour = Colour(0x44, 0x44, 0x44);
    /// Grid lines.
    pub const GRID: Colour = Colour(0xe3, 0xe3, 0xe3);
    /// Secondary text and markers.
    pub const MUTED: Colour = Colour(0x77, 0x77, 0x77);
    /// Okabe–Ito vermillion: the robot in the trajectory figure, reference lines.
    pub const VERMILLION: Colour = Colour(0xd5, 0x5e, 0x00);
    /// Okabe–Ito blue: the human in the trajectory figure.
    pub const BLUE: Colour = Colour(0x00, 0x72, 0xb2);

    /// This colour mixed with white (`amount` 0 = unchanged, 1 = white).
    pub fn lighten(self, amount: f64) -> Colour {
        let a = amount.clamp(0.0, 1.0);
        let mix = |c: u8| (f64::from(c) + (255.0 - f64::from(c)) * a).round() as u8;
        Colour(mix(self.0), mix(self.1), mix(self.2))
    }
}

impl fmt::Display for Colour {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }
}

/// The controllers of the paper and their colours (Okabe–Ito; yellow, which is hard to see
/// on white, is replaced by grey).
const KNOWN: &[(&str, Colour)] = &[
    ("bait-trust", Colour(0x00, 0x72, 0xb2)),                 // blue
    ("bait-infl", Colour(0xd5, 0x5e, 0x00)),                  // vermillion
    ("bait-adapt", Colour(0x00, 0x9e, 0x73)),                 // bluish green
    ("stackelberg", Colour(0xe6, 0x9f, 0x00)),                // orange
    ("belief-entropy-stackelberg", Colour(0xcc, 0x79, 0xa7)), // reddish purple
    ("transparent-assertive", Colour(0x56, 0xb4, 0xe9)),      // sky blue
    ("keep-lane", Colour(0x00, 0x00, 0x00)),                  // black
    ("scripted-merge", Colour(0x99, 0x99, 0x99)),             // grey
];

/// Colours for controllers not in the list above (Paul Tol's muted scheme).
const EXTRA: &[Colour] = &[
    Colour(0x88, 0x22, 0x55),
    Colour(0x44, 0xaa, 0x99),
    Colour(0x99, 0x99, 0x33),
    Colour(0x33, 0x22, 0x88),
    Colour(0xdd, 0xcc, 0x77),
];

/// The colour of a controller, by name: fixed for the paper's controllers, and for any other
/// name chosen from a spare palette by a hash of the name (so still the same in every figure).
pub fn controller_colour(name: &str) -> Colour {
    if let Some((_, c)) = KNOWN.iter().find(|(n, _)| *n == name) {
        return *c;
    }
    // FNV-1a: stable across runs and platforms.
    let h = name.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    EXTRA[(h % EXTRA.len() as u64) as usize]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_controllers_have_distinct_colours() {
        for (i, (_, a)) in KNOWN.iter().enumerate() {
            for (_, b) in &KNOWN[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert_eq!(controller_colour("keep-lane"), Colour::BLACK);
        assert_eq!(
            controller_colour("something-new"),
            controller_colour("something-new")
        );
    }

    #[test]
    fn colours_print_as_hex() {
        assert_eq!(Colour(0xd5, 0x5e, 0x00).to_string(), "#d55e00");
        assert_eq!(Colour::BLACK.lighten(1.0), Colour::WHITE);
    }
}
