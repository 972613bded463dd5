//! The bus subscriptions a viewer or recorder of the live cart needs — the pose, GNSS, INS,
//! vehicle state, every other process's health, and optionally the IMU — drained into a
//! [`Sink`] on each wake. One place for `trolley-foxglove` and `trolley record --mcap`, so they
//! show and record the same things.

pub use crate::Sink;
use trolley_bus::wait::Input as WaitInput;
use trolley_bus::{Bus, BusError, ProcessName, Subscriber, Topic};
use trolley_msgs::{GnssFix, Health, ImuSample, InsSolution, Pose, VehicleState};

/// The subscriptions.
pub struct Tap {
    imu: Option<Subscriber<ImuSample>>,
    vehicle: Subscriber<VehicleState>,
    ins: Subscriber<InsSolution>,
    gnss: Subscriber<GnssFix>,
    poses: Subscriber<Pose>,
    healths: Vec<Subscriber<Health>>,
}

impl Tap {
    /// Subscribes on `bus`: the IMU too when `imu`; the health of every process but `me`.
    pub fn open(bus: &Bus, imu: bool, me: Option<ProcessName>) -> Result<Self, BusError> {
        Ok(Tap {
            imu: imu.then(|| bus.subscriber(Topic::Imu)).transpose()?,
            vehicle: bus.subscriber(Topic::Vehicle)?,
            ins: bus.subscriber(Topic::Ins)?,
            gnss: bus.subscriber(Topic::Gnss)?,
            poses: bus.subscriber(Topic::Pose)?,
            healths: ProcessName::ALL
                .iter()
                .filter(|p| Some(**p) != me)
                .map(|p| bus.subscriber(Topic::Health(*p)))
                .collect::<Result<_, _>>()?,
        })
    }

    /// One wait input per subscription, no deadlines.
    pub fn wait_inputs(&self) -> Vec<WaitInput<'_>> {
        let input = |listener| WaitInput {
            listener,
            deadline: None,
        };
        let mut v: Vec<WaitInput<'_>> = self.imu.iter().map(|s| input(s.listener())).collect();
        v.push(input(self.vehicle.listener()));
        v.push(input(self.ins.listener()));
        v.push(input(self.gnss.listener()));
        v.push(input(self.poses.listener()));
        v.extend(self.healths.iter().map(|h| input(h.listener())));
        v
    }

    /// Hands everything received to `sink`: the inputs first (IMU, vehicle, INS, GNSS), then the
    /// poses, then health; returns the samples lost to queue overflow since the last drain,
    /// every topic together.
    pub fn drain(&self, sink: &mut (impl Sink + ?Sized)) -> u64 {
        let mut lost = 0;
        if let Some(imu) = &self.imu {
            lost += imu.drain(|m| sink.imu(m)).map_or(0, |d| d.lost);
        }
        lost += self
            .vehicle
            .drain(|v| sink.vehicle(v))
            .map_or(0, |d| d.lost);
        lost += self.ins.drain(|i| sink.ins(i)).map_or(0, |d| d.lost);
        lost += self.gnss.drain(|g| sink.gnss(g)).map_or(0, |d| d.lost);
        lost += self.poses.drain(|p| sink.pose(p)).map_or(0, |d| d.lost);
        for h in &self.healths {
            lost += h.drain(|m| sink.health(m)).map_or(0, |d| d.lost);
        }
        lost
    }
}
