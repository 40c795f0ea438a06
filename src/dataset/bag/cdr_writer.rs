//! Test support: a CDR writer and the two message types, written from the specification.

/// A little-endian CDR writer from the specification: each primitive aligned to its size,
/// counted from the end of the 4-byte encapsulation header; strings as a u32 length that
/// includes the terminating NUL, then the bytes.
pub(super) struct Writer(pub(super) Vec<u8>);

impl Writer {
    pub(super) fn new(kind: u8) -> Self {
        Writer(vec![0, kind, 0, 0])
    }
    pub(super) fn align(&mut self, n: usize) {
        while !(self.0.len() - 4).is_multiple_of(n) {
            self.0.push(0xAA);
        }
    }
    pub(super) fn i32(&mut self, v: i32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn f64(&mut self, v: f64) {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
}

/// An Odometry message: stamp, frame ids, pose (x, y, z, quaternion), its covariance,
/// twist (linear x = `twist[0]`, angular z = `twist[1]`, the rest distinct) and the twist's covariance, each covariance entry distinct.
pub(super) fn odometry(
    frame: &str,
    child: &str,
    stamp: (i32, u32),
    pose: [f64; 3],
    yaw: f64,
    twist: [f64; 2],
) -> Vec<u8> {
    let mut w = Writer::new(0x01);
    w.i32(stamp.0);
    w.u32(stamp.1);
    w.string(frame);
    w.string(child);
    for v in pose {
        w.f64(v);
    }
    for q in [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()] {
        w.f64(q);
    }
    for i in 0..36 {
        w.f64(100.0 + i as f64);
    }
    for v in [twist[0], -7.0, -8.0, -9.0, -10.0, twist[1]] {
        w.f64(v);
    }
    for i in 0..36 {
        w.f64(200.0 + i as f64);
    }
    w.0
}

/// A Twist message: linear x = `v`, angular z = `w`, the four other components distinct.
pub(super) fn twist(v: f64, w: f64) -> Vec<u8> {
    let mut out = Writer::new(0x01);
    for x in [v, 9.0, 8.0, 7.0, 6.0, w] {
        out.f64(x);
    }
    out.0
}
