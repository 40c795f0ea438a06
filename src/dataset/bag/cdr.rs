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

pub(super) fn decode_twist(buf: &[u8]) -> Result<[f64; 2], String> {
    let mut c = Cdr::new(buf)?;
    let v = c.f64()?;
    c.skip_f64s(4)?;
    let w = c.f64()?;
    Ok([v, w])
}
