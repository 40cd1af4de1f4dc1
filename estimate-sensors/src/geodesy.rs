//! WGS-84 geodesy: geodetic ↔ ECEF ↔ local ENU, exactly on the ellipsoid (no flat-earth
//! approximation), and the haversine great-circle distance.
//!
//! Angles are radians inside the library; [`Geodetic::from_degrees`] and the `*_deg` accessors
//! convert at the file boundary (files give latitude and longitude in degrees). The local
//! navigation frame of the project is ENU (x east, y north, z up) about an origin fixed once (see
//! [`crate::gnss::Datum`]).
//!
//! Checked against pymap3d 3.2 on ~200 cases (poles, the antimeridian, LEO/GEO altitudes): see
//! `tests/gnss_geodesy.rs` and `tests/data/geodesy/gen_geodesy_golden.py`.

use nalgebra::{Matrix3, Vector3};

/// WGS-84 semi-major axis `a` [m].
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS-84 flattening `f = 1/298.257223563`.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS-84 semi-minor axis `b = a (1 − f)` [m].
pub const WGS84_B: f64 = WGS84_A * (1.0 - WGS84_F);
/// WGS-84 first eccentricity squared `e² = f (2 − f)`.
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);
/// Mean Earth radius `R₁ = (2a + b)/3 = 6 371 008.8 m` (IUGG), the default radius of
/// [`haversine_distance`]. Bakirci et al. only say "R is the Earth's radius"; the often-quoted
/// 6371 km differs by 8.8 m (1.4 ppm), pass it explicitly to [`haversine_distance_with_radius`]
/// to reproduce such numbers.
pub const MEAN_EARTH_RADIUS: f64 = 6_371_008.8;

/// A WGS-84 geodetic position: latitude and longitude in radians, ellipsoidal height in metres.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Geodetic {
    /// Geodetic latitude φ [rad], positive north, in [−π/2, π/2].
    pub lat: f64,
    /// Longitude λ [rad], positive east, in (−π, π].
    pub lon: f64,
    /// Height above the ellipsoid h [m].
    pub alt: f64,
}

impl Geodetic {
    /// A position from latitude and longitude in radians and height in metres.
    pub fn new(lat: f64, lon: f64, alt: f64) -> Self {
        Self { lat, lon, alt }
    }

    /// A position from latitude and longitude in degrees (as files give them) and height in
    /// metres.
    pub fn from_degrees(lat_deg: f64, lon_deg: f64, alt: f64) -> Self {
        Self::new(lat_deg.to_radians(), lon_deg.to_radians(), alt)
    }

    /// Latitude in degrees.
    pub fn lat_deg(&self) -> f64 {
        self.lat.to_degrees()
    }

    /// Longitude in degrees.
    pub fn lon_deg(&self) -> f64 {
        self.lon.to_degrees()
    }

    /// Whether the latitude is within ±90°, the longitude within ±180° (or ±2π rad, tolerated)
    /// and every field finite.
    pub fn is_valid(&self) -> bool {
        self.lat.is_finite()
            && self.lon.is_finite()
            && self.alt.is_finite()
            && self.lat.abs() <= std::f64::consts::FRAC_PI_2 + 1e-12
            && self.lon.abs() <= 2.0 * std::f64::consts::PI
    }

    /// This position in Earth-centred Earth-fixed coordinates (see [`geodetic_to_ecef`]).
    pub fn to_ecef(&self) -> Vector3<f64> {
        geodetic_to_ecef(self)
    }
}

/// Prime-vertical radius of curvature `N(φ) = a / √(1 − e² sin²φ)`.
fn prime_vertical_radius(sin_lat: f64) -> f64 {
    WGS84_A / (1.0 - WGS84_E2 * sin_lat * sin_lat).sqrt()
}

/// Geodetic → ECEF (closed form): `x = (N + h) cos φ cos λ`, `y = (N + h) cos φ sin λ`,
/// `z = (N (1 − e²) + h) sin φ`.
pub fn geodetic_to_ecef(g: &Geodetic) -> Vector3<f64> {
    let (sl, cl) = g.lat.sin_cos();
    let (so, co) = g.lon.sin_cos();
    let n = prime_vertical_radius(sl);
    Vector3::new(
        (n + g.alt) * cl * co,
        (n + g.alt) * cl * so,
        (n * (1.0 - WGS84_E2) + g.alt) * sl,
    )
}

/// ECEF → geodetic, accurate to well below 1e-9° and 1e-6 m from the Earth's centre region out
/// to beyond GEO altitude.
///
/// Fixed-point iteration on the latitude, `φ ← atan2(z, p (1 − e² N/(N + h)))`, with the height
/// in the form `h = p cos φ + z sin φ − a √(1 − e² sin²φ)` that stays exact at the poles
/// (`p = √(x² + y²)`). The map contracts by about `e² N/(N + h) < 0.007` per step, so a handful
/// of iterations reach machine precision; it stops when the update is below 1e-15 rad.
pub fn ecef_to_geodetic(ecef: &Vector3<f64>) -> Geodetic {
    let (x, y, z) = (ecef.x, ecef.y, ecef.z);
    let p = x.hypot(y);
    let lon = y.atan2(x);
    if p == 0.0 && z == 0.0 {
        // The centre of the Earth: any latitude; report the equator.
        return Geodetic::new(0.0, lon, -WGS84_A);
    }
    let height = |lat: f64| {
        let (s, c) = lat.sin_cos();
        p * c + z * s - WGS84_A * (1.0 - WGS84_E2 * s * s).sqrt()
    };
    let mut lat = z.atan2(p * (1.0 - WGS84_E2));
    for _ in 0..30 {
        let n = prime_vertical_radius(lat.sin());
        let h = height(lat);
        let next = z.atan2(p * (1.0 - WGS84_E2 * n / (n + h)));
        let done = (next - lat).abs() < 1e-15;
        lat = next;
        if done {
            break;
        }
    }
    Geodetic::new(lat, lon, height(lat))
}

/// The rotation taking ECEF vectors to ENU at latitude `lat`, longitude `lon` (rows: east, north,
/// up unit vectors in ECEF).
pub fn ecef_to_enu_rotation(lat: f64, lon: f64) -> Matrix3<f64> {
    let (sl, cl) = lat.sin_cos();
    let (so, co) = lon.sin_cos();
    Matrix3::new(-so, co, 0.0, -sl * co, -sl * so, cl, cl * co, cl * so, sl)
}

/// A local east-north-up frame tangent to the WGS-84 ellipsoid at an origin.
///
/// # Example
///
/// ```
/// use estimate_sensors::geodesy::{EnuFrame, Geodetic};
///
/// let origin = Geodetic::from_degrees(42.375812, -71.147394, 7.3);
/// let frame = EnuFrame::new(origin);
/// // A point 0.001° north of the origin is ~111 m north, a few mm below the tangent plane.
/// let p = Geodetic::from_degrees(42.376812, -71.147394, 7.3);
/// let enu = frame.to_enu(&p);
/// assert!(enu.x.abs() < 1e-6 && (enu.y - 111.08).abs() < 0.05 && enu.z < 0.0);
/// // And back, exactly.
/// let q = frame.from_enu(&enu);
/// assert!((q.lat - p.lat).abs() < 1e-14 && (q.alt - p.alt).abs() < 1e-6);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnuFrame {
    origin: Geodetic,
    origin_ecef: Vector3<f64>,
    rotation: Matrix3<f64>,
}

impl EnuFrame {
    /// The ENU frame at `origin`.
    pub fn new(origin: Geodetic) -> Self {
        Self {
            origin,
            origin_ecef: geodetic_to_ecef(&origin),
            rotation: ecef_to_enu_rotation(origin.lat, origin.lon),
        }
    }

    /// The frame's origin.
    pub fn origin(&self) -> Geodetic {
        self.origin
    }

    /// The origin in ECEF [m].
    pub fn origin_ecef(&self) -> Vector3<f64> {
        self.origin_ecef
    }

    /// The rotation ECEF → ENU (its transpose maps ENU → ECEF).
    pub fn rotation(&self) -> Matrix3<f64> {
        self.rotation
    }

    /// An ECEF point expressed in this ENU frame.
    pub fn ecef_to_enu(&self, ecef: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * (ecef - self.origin_ecef)
    }

    /// An ENU point of this frame in ECEF.
    pub fn enu_to_ecef(&self, enu: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transpose() * enu + self.origin_ecef
    }

    /// A geodetic position expressed in this ENU frame [m].
    pub fn to_enu(&self, g: &Geodetic) -> Vector3<f64> {
        self.ecef_to_enu(&geodetic_to_ecef(g))
    }

    /// The geodetic position of an ENU point of this frame.
    pub fn from_enu(&self, enu: &Vector3<f64>) -> Geodetic {
        ecef_to_geodetic(&self.enu_to_ecef(enu))
    }
}

/// Great-circle distance [m] on the sphere of mean radius [`MEAN_EARTH_RADIUS`] by the haversine
/// formula, Bakirci et al., eqs. 35-37: `α = sin²(Δφ/2) + cos φ₁ cos φ₂ sin²(Δλ/2)`,
/// `β = 2 atan2(√α, √(1 − α))`, `d = R β`. Latitudes/longitudes in radians.
pub fn haversine_distance(a: &Geodetic, b: &Geodetic) -> f64 {
    haversine_distance_with_radius(a, b, MEAN_EARTH_RADIUS)
}

/// [`haversine_distance`] on a sphere of the given radius [m] (Bakirci et al., eqs. 35-37).
pub fn haversine_distance_with_radius(a: &Geodetic, b: &Geodetic, radius: f64) -> f64 {
    let s_dlat = ((b.lat - a.lat) / 2.0).sin();
    let s_dlon = ((b.lon - a.lon) / 2.0).sin();
    // eq. 35; clamped against round-off so √(1 − α) stays real
    let alpha = (s_dlat * s_dlat + a.lat.cos() * b.lat.cos() * s_dlon * s_dlon).clamp(0.0, 1.0);
    let beta = 2.0 * alpha.sqrt().atan2((1.0 - alpha).sqrt()); // eq. 36
    radius * beta // eq. 37
}
