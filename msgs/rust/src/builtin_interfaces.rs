//! `builtin_interfaces`: [`Time`] and [`Duration`], with conversions to and from ros2-client's types.

use ros2_client::builtin_interfaces as rc;

ros_message! {
    "builtin_interfaces/msg/Time";
    /// A point in time: seconds and nanoseconds since the Unix epoch (or since the start of
    /// simulated time). `nanosec` is in `[0, 1e9)`.
    #[derive(Copy, Eq, Hash, PartialOrd, Ord)]
    pub struct Time {
        pub sec: i32,
        pub nanosec: u32,
    }
}

ros_message! {
    "builtin_interfaces/msg/Duration";
    /// A time span: `sec + nanosec * 1e-9` seconds, `nanosec` in `[0, 1e9)` (negative spans have
    /// negative `sec`).
    #[derive(Copy, Eq, Hash, PartialOrd, Ord)]
    pub struct Duration {
        pub sec: i32,
        pub nanosec: u32,
    }
}

impl Time {
    pub const fn new(sec: i32, nanosec: u32) -> Self {
        Time { sec, nanosec }
    }

    /// The system clock's current time (saturating at the i32 second range).
    pub fn now() -> Self {
        rc::Time::now().into()
    }

    /// Nanoseconds since the epoch.
    pub fn to_nanos(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    /// From nanoseconds since the epoch (floor division, saturating at the i32 second range).
    pub fn from_nanos(nanos: i64) -> Self {
        let (sec, nanosec) = split_nanos(nanos);
        Time { sec, nanosec }
    }
}

impl Duration {
    pub const fn new(sec: i32, nanosec: u32) -> Self {
        Duration { sec, nanosec }
    }

    pub fn to_nanos(&self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    pub fn from_nanos(nanos: i64) -> Self {
        let (sec, nanosec) = split_nanos(nanos);
        Duration { sec, nanosec }
    }

    /// From seconds (rounded to the nearest nanosecond, saturating).
    pub fn from_secs_f64(secs: f64) -> Self {
        Self::from_nanos((secs * 1e9).round() as i64)
    }

    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

fn split_nanos(nanos: i64) -> (i32, u32) {
    let sec = nanos.div_euclid(1_000_000_000);
    let nanosec = nanos.rem_euclid(1_000_000_000) as u32;
    if sec > i64::from(i32::MAX) {
        (i32::MAX, 999_999_999)
    } else if sec < i64::from(i32::MIN) {
        (i32::MIN, 0)
    } else {
        (sec as i32, nanosec)
    }
}

impl From<rc::Time> for Time {
    fn from(t: rc::Time) -> Self {
        Time::from_nanos(t.to_nanos())
    }
}

impl From<Time> for rc::Time {
    fn from(t: Time) -> Self {
        rc::Time::new(t.sec, t.nanosec)
    }
}

impl From<rc::Duration> for Duration {
    fn from(d: rc::Duration) -> Self {
        Duration::from_nanos(d.to_nanos())
    }
}

impl From<Duration> for rc::Duration {
    fn from(d: Duration) -> Self {
        rc::Duration::from_nanos(d.to_nanos())
    }
}

impl From<std::time::Duration> for Duration {
    fn from(d: std::time::Duration) -> Self {
        Duration::from_nanos(i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
    }
}
