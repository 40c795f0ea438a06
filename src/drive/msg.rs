//! The ROS 2 messages `mpcrl drive` speaks, as serde structs in the field order of their `.msg`
//! definitions: CDR (RustDDS's serializer) then puts them on the wire as ROS 2 does. Fixed-size
//! arrays of 36 go through serde as `[[f64; 6]; 6]` (serde's arrays stop at 32; a fixed array has
//! no length prefix in CDR either way).

use serde::{Deserialize, Serialize};

/// DDS type name of `nav_msgs/msg/Odometry`.
pub const ODOMETRY_TYPE: &str = "nav_msgs::msg::dds_::Odometry_";
/// DDS type name of `geometry_msgs/msg/Twist`.
pub const TWIST_TYPE: &str = "geometry_msgs::msg::dds_::Twist_";
/// DDS type name of `geometry_msgs/msg/TwistStamped`.
pub const TWIST_STAMPED_TYPE: &str = "geometry_msgs::msg::dds_::TwistStamped_";

/// `builtin_interfaces/msg/Time`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl Time {
    /// The time `ns` nanoseconds since the Unix epoch.
    pub fn from_nanos(ns: i64) -> Self {
        Time {
            sec: ns.div_euclid(1_000_000_000) as i32,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        }
    }

    /// Seconds since the Unix epoch.
    pub fn secs(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// Nanoseconds since the Unix epoch.
    pub fn nanos(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }
}

/// `std_msgs/msg/Header`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Stamp.
    pub stamp: Time,
    /// Frame id.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    /// The yaw (rotation about z) of the orientation, in (−π, π]; the quaternion need not be
    /// normalised.
    pub fn yaw(&self) -> f64 {
        let n = (self.x * self.x + self.y * self.y + self.z * self.z + self.w * self.w).sqrt();
        crate::dataset::quaternion_yaw(self.x / n, self.y / n, self.z / n, self.w / n)
    }

    /// A rotation by `yaw` about z.
    pub fn from_yaw(yaw: f64) -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: (yaw / 2.0).sin(),
            w: (yaw / 2.0).cos(),
        }
    }
}

/// `geometry_msgs/msg/Pose` (position as a `Point`, same layout as `Vector3`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// Pose.
    pub pose: Pose,
    /// Row-major 6 × 6 covariance.
    pub covariance: [[f64; 6]; 6],
}

/// `geometry_msgs/msg/Twist`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity [m/s].
    pub linear: Vector3,
    /// Angular velocity [rad/s].
    pub angular: Vector3,
}

impl Twist {
    /// The command (v, ω) of a differential-drive robot.
    pub fn of(u: [f64; 2]) -> Self {
        Twist {
            linear: Vector3 {
                x: u[0],
                ..Vector3::default()
            },
            angular: Vector3 {
                z: u[1],
                ..Vector3::default()
            },
        }
    }
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// Twist.
    pub twist: Twist,
    /// Row-major 6 × 6 covariance.
    pub covariance: [[f64; 6]; 6],
}

/// `geometry_msgs/msg/TwistStamped`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    /// Header.
    pub header: Header,
    /// Twist.
    pub twist: Twist,
}

/// `nav_msgs/msg/Odometry`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Header (frame `odom`).
    pub header: Header,
    /// Child frame (`base_footprint`).
    pub child_frame_id: String,
    /// Pose in the header's frame.
    pub pose: PoseWithCovariance,
    /// Twist in the child frame.
    pub twist: TwistWithCovariance,
}

impl Odometry {
    /// The planar pose [x, y, yaw] (world frame), or `None` when any part is not finite.
    pub fn planar(&self) -> Option<[f64; 3]> {
        let p = &self.pose.pose;
        let q = p.orientation;
        let finite = [p.position.x, p.position.y, q.x, q.y, q.z, q.w]
            .iter()
            .all(|v| v.is_finite());
        let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
        (finite && norm > 1e-9).then(|| [p.position.x, p.position.y, q.yaw()])
    }
}

/// The CDR bytes of `m` as a bag stores them: the 4-byte encapsulation header (little-endian
/// CDR) and the body.
pub fn cdr_message<T: Serialize>(m: &T) -> Result<Vec<u8>, String> {
    use rustdds::no_key::SerializerAdapter;
    let body = rustdds::CDRSerializerAdapter::<T>::to_bytes(m).map_err(|e| format!("{e:?}"))?;
    let mut out = Vec::with_capacity(4 + body.len());
    out.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
    out.extend_from_slice(&body);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustdds::{CDRDeserializerAdapter, CDRSerializerAdapter};

    fn roundtrip<T: Serialize + for<'de> Deserialize<'de>>(m: &T) -> (Vec<u8>, T) {
        use rustdds::no_key::{DeserializerAdapter, SerializerAdapter};
        let body = CDRSerializerAdapter::<T>::to_bytes(m).unwrap();
        let back = CDRDeserializerAdapter::<T>::from_bytes(
            &body,
            rustdds::RepresentationIdentifier::CDR_LE,
        )
        .unwrap();
        (super::cdr_message(m).unwrap(), back)
    }

    /// The yaw of a quaternion made from a yaw is that yaw, in every quadrant and unnormalised.
    #[test]
    fn yaw_from_quaternion() {
        for k in -7..=7 {
            let yaw = 0.45 * f64::from(k);
            let q = Quaternion::from_yaw(yaw);
            let want = yaw.sin().atan2(yaw.cos());
            assert!((q.yaw() - want).abs() < 1e-12, "{yaw}");
            let s = Quaternion {
                x: 3.0 * q.x,
                y: 3.0 * q.y,
                z: 3.0 * q.z,
                w: 3.0 * q.w,
            };
            assert!((s.yaw() - want).abs() < 1e-12, "{yaw} scaled");
        }
    }

    /// An odometry message is laid out as ROS 2's CDR: the harness's own bag decoder (written
    /// from the `.msg` definitions, apart from serde) reads the pose and twist back.
    #[test]
    fn odometry_is_ros2_cdr() {
        let mut m = Odometry {
            header: Header {
                stamp: Time {
                    sec: 17,
                    nanosec: 250_000_000,
                },
                frame_id: "odom".into(),
            },
            child_frame_id: "base_footprint".into(),
            ..Odometry::default()
        };
        m.pose.pose.position = Vector3 {
            x: 1.5,
            y: -2.0,
            z: 0.0,
        };
        m.pose.pose.orientation = Quaternion::from_yaw(0.7);
        m.twist.twist = Twist::of([0.2, -0.3]);
        let (bytes, back) = roundtrip(&m);
        assert_eq!(back, m);
        let o = crate::dataset::decode_odometry_cdr(&bytes).unwrap();
        assert_eq!(o.0, 17_250_000_000);
        assert_eq!([o.1[0], o.1[1]], [1.5, -2.0]);
        assert!((o.1[2] - 0.7).abs() < 1e-12);
        assert_eq!(o.2, [0.2, -0.3]);
        let (tb, _) = roundtrip(&Twist::of([0.1, 0.5]));
        assert_eq!(crate::dataset::decode_twist_cdr(&tb).unwrap(), [0.1, 0.5]);
    }

    /// A non-finite or zero quaternion gives no pose.
    #[test]
    fn bad_odometry_gives_no_pose() {
        let mut m = Odometry::default();
        assert!(m.planar().is_some());
        m.pose.pose.orientation.w = 0.0;
        assert!(m.planar().is_none());
        m.pose.pose.orientation.w = 1.0;
        m.pose.pose.position.x = f64::NAN;
        assert!(m.planar().is_none());
    }

    /// A drive's bag reads back through the dataset reader with the commands as sent, plain or
    /// stamped (the reader takes a `TwistStamped` topic's twist).
    #[test]
    fn the_bag_reads_back_plain_and_stamped() {
        let dir = tempfile::tempdir().unwrap();
        let sec = 1_000_000_000i64;
        let odom: Vec<(i64, Vec<u8>)> = (1..=3)
            .map(|k| {
                let mut m = Odometry::default();
                m.header.stamp = Time::from_nanos(k * sec);
                m.pose.pose.position.x = k as f64;
                (k * sec + 1000, super::cdr_message(&m).unwrap())
            })
            .collect();
        for stamped in [false, true] {
            let cmd: Vec<(i64, Vec<u8>)> = [(sec / 2, 0.1), (3 * sec / 2, 0.2)]
                .iter()
                .map(|&(t, v)| {
                    let b = if stamped {
                        super::cdr_message(&crate::drive::link::stamped([v, -v], t))
                    } else {
                        super::cdr_message(&Twist::of([v, -v]))
                    };
                    (t, b.unwrap())
                })
                .collect();
            let path = dir.path().join(format!("bag-{stamped}.mcap"));
            assert_eq!(
                crate::dataset::write_bag(&path, &odom, &cmd, stamped).unwrap(),
                5
            );
            let (_, tr) =
                crate::dataset::load(&path, &crate::dataset::LoadOptions::default()).unwrap();
            assert_eq!(tr.x, [1.0, 2.0, 3.0]);
            assert_eq!(tr.t, [0.0, 1.0, 2.0]);
            assert_eq!(
                tr.cmd.unwrap(),
                [[0.1, -0.1], [0.2, -0.2], [0.2, -0.2]],
                "stamped {stamped}"
            );
        }
    }
}
