//! The CDR decoding of the two message types read from bags, shared by both storages
//! (sqlite3 `.db3` and MCAP): `nav_msgs/msg/Odometry` and `geometry_msgs/msg/Twist`.

use super::super::quaternion_yaw;

/// A little-endian CDR reader; alignment is relative to the end of the 4-byte encapsulation header.
struct Cdr<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Cdr<'a> {
    fn new(buf: &'a [u8]) -> Result<Self, String> {
        if buf.len() < 4 {
            return Err(format!(
                "message of {} bytes is too short for CDR",
                buf.len()
            ));
        }
        match buf[1] {
            0x01 | 0x03 => Ok(Cdr { buf, pos: 4 }),
            0x00 | 0x02 => Err("big-endian CDR is not supported".into()),
            k => Err(format!("unknown CDR encapsulation {k:#x}")),
        }
    }
    fn take(&mut self, n: usize, align: usize) -> Result<&'a [u8], String> {
        let rel = self.pos - 4;
        self.pos += (align - rel % align) % align;
        let end = self.pos.checked_add(n).ok_or("overflow")?;
        if end > self.buf.len() {
            return Err(format!(
                "truncated message: needs {end} bytes, has {}",
                self.buf.len()
            ));
        }
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(
            self.take(4, 4)?.try_into().expect("4 bytes"),
        ))
    }
    fn i32(&mut self) -> Result<i32, String> {
        Ok(i32::from_le_bytes(
            self.take(4, 4)?.try_into().expect("4 bytes"),
        ))
    }
    fn f64(&mut self) -> Result<f64, String> {
        let v = f64::from_le_bytes(self.take(8, 8)?.try_into().expect("8 bytes"));
        if crate::input::in_range(v) {
            Ok(v)
        } else {
            Err(format!(
                "number in message: {}",
                crate::input::out_of_range(v)
            ))
        }
    }
    fn string(&mut self) -> Result<(), String> {
        let n = self.u32()? as usize;
        self.take(n, 1)?;
        Ok(())
    }
    fn skip_f64s(&mut self, n: usize) -> Result<(), String> {
        self.take(8 * n, 8)?;
        Ok(())
    }
}

pub(super) struct Odometry {
    pub(super) stamp_ns: i64,
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) yaw: f64,
    pub(super) v: f64,
    pub(super) omega: f64,
}

pub(super) fn decode_odometry(buf: &[u8]) -> Result<Odometry, String> {
    let mut c = Cdr::new(buf)?;
    let sec = c.i32()?;
    let nsec = c.u32()?;
    c.string()?; // header.frame_id
    c.string()?; // child_frame_id
    let x = c.f64()?;
    let y = c.f64()?;
    let _z = c.f64()?;
    let q = [c.f64()?, c.f64()?, c.f64()?, c.f64()?];
    c.skip_f64s(36)?; // pose covariance
    let v = c.f64()?;
    c.skip_f64s(2)?;
    c.skip_f64s(2)?; // angular x, y
    let omega = c.f64()?;
    Ok(Odometry {
        stamp_ns: sec as i64 * 1_000_000_000 + nsec as i64,
        x,
        y,
        yaw: quaternion_yaw(q[0], q[1], q[2], q[3]),
        v,
        omega,
    })
}

/// The `geometry_msgs/msg/Twist` inside a `TwistStamped` (its header skipped), as the CDR bytes of
/// a plain `Twist`: a bag's stamped commands read as the plain ones are.
pub(super) fn twist_of_stamped(buf: &[u8]) -> Result<Vec<u8>, String> {
    let mut c = Cdr::new(buf)?;
    c.i32()?; // header.stamp.sec
    c.u32()?; // header.stamp.nanosec
    c.string()?; // header.frame_id
    let mut out = vec![0x00, 0x01, 0x00, 0x00];
    for _ in 0..6 {
        out.extend_from_slice(&c.f64()?.to_le_bytes());
    }
    Ok(out)
}

pub(super) fn decode_twist(buf: &[u8]) -> Result<[f64; 2], String> {
    let mut c = Cdr::new(buf)?;
    let v = c.f64()?;
    c.skip_f64s(4)?;
    let w = c.f64()?;
    Ok([v, w])
}

#[cfg(test)]
mod tests {
    use super::super::cdr_writer::{odometry, Writer};
    use super::*;

    /// Frame ids of every length modulo 8 move the alignment of everything after them.
    #[test]
    fn odometry_decodes_whatever_the_padding() {
        for (frame, child) in [
            ("odom", "base_footprint"),
            ("", ""),
            ("o", "ab"),
            ("odom12", "b"),
        ] {
            let msg = odometry(
                frame,
                child,
                (12, 345_000_000),
                [1.5, -2.25, 0.0],
                0.7,
                [0.18, 1.25],
            );
            let o = decode_odometry(&msg).unwrap();
            assert_eq!(o.stamp_ns, 12_345_000_000, "{frame:?}");
            assert_eq!(
                (o.x, o.y, o.v, o.omega),
                (1.5, -2.25, 0.18, 1.25),
                "{frame:?}"
            );
            assert!((o.yaw - 0.7).abs() < 1e-15, "{frame:?}: {}", o.yaw);
        }
        // a negative second (a stamp before the epoch) with its positive nanoseconds
        let o = decode_odometry(&odometry(
            "a",
            "b",
            (-2, 500_000_000),
            [0.0; 3],
            0.0,
            [0.18, 1.25],
        ))
        .unwrap();
        assert_eq!(o.stamp_ns, -1_500_000_000);
    }

    #[test]
    fn twist_decodes_linear_x_and_angular_z() {
        let mut w = Writer::new(0x01);
        for v in [0.2, 9.0, 9.0, 9.0, 9.0, -1.5] {
            w.f64(v);
        }
        assert_eq!(decode_twist(&w.0).unwrap(), [0.2, -1.5]);
        // the encapsulation with parameter list (0x03) reads the same
        let mut w3 = w.0.clone();
        w3[1] = 0x03;
        assert_eq!(decode_twist(&w3).unwrap(), [0.2, -1.5]);
        let short = &w.0[..w.0.len() - 1];
        let e = decode_twist(short).unwrap_err();
        assert!(
            e.contains("truncated") && e.contains("needs 52 bytes, has 51"),
            "{e}"
        );
    }

    /// Refusals: a message shorter than its header, a big-endian or unknown encapsulation, a
    /// string longer than the message, a number out of range, and the last byte missing.
    #[test]
    fn malformed_messages_are_refused_with_a_reason() {
        let good = odometry("odom", "base", (1, 0), [1.0, 2.0, 0.0], 0.0, [0.18, 1.25]);
        let e = |b: &[u8]| decode_odometry(b).err().unwrap_or_default();
        assert!(
            e(&good[..3]).contains("3 bytes is too short"),
            "{}",
            e(&good[..3])
        );
        for (kind, why) in [(0x00, "big-endian"), (0x02, "big-endian"), (0x07, "0x7")] {
            let mut b = good.clone();
            b[1] = kind;
            assert!(e(&b).contains(why), "{kind}: {}", e(&b));
        }
        let mut long = good.clone();
        long[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(e(&long).contains("truncated"), "{}", e(&long));
        let nan = odometry(
            "odom",
            "base",
            (1, 0),
            [f64::NAN, 2.0, 0.0],
            0.0,
            [0.18, 1.25],
        );
        assert!(e(&nan).contains("not a finite number"), "{}", e(&nan));
        let big = odometry("odom", "base", (1, 0), [1.0, 2e12, 0.0], 0.0, [0.18, 1.25]);
        assert!(e(&big).contains("above the limit"), "{}", e(&big));
        // everything up to the angular z is read: cut inside it
        let needed = good.len() - 36 * 8;
        assert!(decode_odometry(&good[..needed]).is_ok());
        assert!(e(&good[..needed - 1]).contains("truncated"));
    }
}
