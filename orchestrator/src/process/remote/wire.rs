//! What crosses the network between a bridge and a `formation host`, byte for byte.
//!
//! Per step one [`StatesMsg`] goes out (bridge to host: the states of step k of every robot the
//! host's controllers read) and one [`CommandsMsg`] comes back (host to bridge: the commands of
//! step k of every robot placed on the host, in placement order). Both are fixed-width
//! little-endian records; every `f64` travels as its IEEE-754 bits, so the host computes on
//! exactly the values the plant published and the plant applies exactly what the host computed.
//!
//! ```text
//! StatesMsg   "FMS1" | step u64 | last u8 | count u32 | count x (robot u32, x y theta v w a_v a_w: 7 x f64)
//! CommandsMsg "FMC1" | step u64 | count u32 | count x Command (step u64, robot u32, mode u32,
//!             v_d w_d r_v r_w tau_l tau_a m_hat i_hat: 8 x f64, parent_age u64, link_fate u64)
//! FailureMsg "FMF1" | step u64 | len u32 | len bytes of UTF-8 text
//! ```
//!
//! A host sends a [`FailureMsg`] instead of the commands of a step when its share of the run
//! has failed there (an agent process died or hung); the bridge reports its text and stops.

use ipc_types::agents_to_plant::Command;
use ipc_types::plant_to_agents::RobotState;

const STATES_MAGIC: &[u8; 4] = b"FMS1";
const COMMANDS_MAGIC: &[u8; 4] = b"FMC1";
const FAILURE_MAGIC: &[u8; 4] = b"FMF1";
/// Bytes of one robot's entry in a [`StatesMsg`].
pub const STATE_BYTES: usize = 4 + 7 * 8;
/// Bytes of one [`Command`] in a [`CommandsMsg`].
pub const COMMAND_BYTES: usize = 8 + 4 + 4 + 8 * 8 + 8 + 8;

/// Why a message from the network cannot be used.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum WireError {
    /// It does not start with the expected magic bytes (another protocol or version).
    #[error("not a {0} message (wrong magic bytes)")]
    Magic(&'static str),
    /// Its length does not match the count it declares.
    #[error("{what} message of {len} bytes, expected {expected}")]
    Length {
        /// Which message.
        what: &'static str,
        /// Bytes received.
        len: usize,
        /// Bytes its header implies.
        expected: usize,
    },
}

/// The states of one step for one host: `(robot id, state)` pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct StatesMsg {
    /// The step k these states belong to.
    pub step: u64,
    /// The run is over: no commands are expected for this message.
    pub last: bool,
    /// The states of the robots the host's controllers read (its own and their parents).
    pub states: Vec<(u32, RobotState)>,
}

/// The commands of one step from one host, one per robot placed there, in placement order.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandsMsg {
    /// The step k these commands belong to.
    pub step: u64,
    /// One command per hosted robot.
    pub commands: Vec<Command>,
}

/// Why a host's share of the run stopped at a step: its answer instead of that step's commands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FailureMsg {
    /// The step the host could not answer.
    pub step: u64,
    /// What happened, for the user (it names the robots).
    pub message: String,
}

impl FailureMsg {
    const HEAD: usize = 4 + 8 + 4;

    /// The message's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(Self::HEAD + self.message.len());
        out.extend_from_slice(FAILURE_MAGIC);
        out.extend_from_slice(&self.step.to_le_bytes());
        out.extend_from_slice(&(self.message.len() as u32).to_le_bytes());
        out.extend_from_slice(self.message.as_bytes());
        out
    }

    /// The message in `bytes` (text that is not UTF-8 is read lossily).
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        check(bytes, "failure", *FAILURE_MAGIC, Self::HEAD, 1)?;
        let mut r = Reader { bytes, at: 4 };
        let step = r.u64();
        let message = String::from_utf8_lossy(&bytes[Self::HEAD..]).into_owned();
        Ok(Self { step, message })
    }
}

fn put_f64s(out: &mut Vec<u8>, xs: &[f64]) {
    for x in xs {
        out.extend_from_slice(&x.to_bits().to_le_bytes());
    }
}

/// Reads little-endian fields from a byte slice whose length was checked beforehand.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let b: [u8; N] = self.bytes[self.at..self.at + N]
            .try_into()
            .expect("length checked");
        self.at += N;
        b
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_bits(self.u64())
    }
}

fn check(
    bytes: &[u8],
    what: &'static str,
    magic: [u8; 4],
    head: usize,
    each: usize,
) -> Result<usize, WireError> {
    if bytes.len() < head || bytes[..4] != magic {
        return Err(WireError::Magic(what));
    }
    let count_at = head - 4;
    let count = u32::from_le_bytes(bytes[count_at..head].try_into().expect("4 bytes")) as usize;
    let expected = head + count * each;
    if bytes.len() != expected {
        return Err(WireError::Length {
            what,
            len: bytes.len(),
            expected,
        });
    }
    Ok(count)
}

impl StatesMsg {
    const HEAD: usize = 4 + 8 + 1 + 4;

    /// The message's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(Self::HEAD + self.states.len() * STATE_BYTES);
        out.extend_from_slice(STATES_MAGIC);
        out.extend_from_slice(&self.step.to_le_bytes());
        out.push(u8::from(self.last));
        out.extend_from_slice(&(self.states.len() as u32).to_le_bytes());
        for (id, s) in &self.states {
            out.extend_from_slice(&id.to_le_bytes());
            put_f64s(&mut out, &[s.x, s.y, s.theta, s.v, s.w, s.a_v, s.a_w]);
        }
        out
    }

    /// The message in `bytes`.
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        let count = check(bytes, "states", *STATES_MAGIC, Self::HEAD, STATE_BYTES)?;
        let mut r = Reader { bytes, at: 4 };
        let step = r.u64();
        let last = r.take::<1>()[0] != 0;
        r.at = Self::HEAD;
        let states = (0..count)
            .map(|_| {
                let id = r.u32();
                let s = RobotState {
                    x: r.f64(),
                    y: r.f64(),
                    theta: r.f64(),
                    v: r.f64(),
                    w: r.f64(),
                    a_v: r.f64(),
                    a_w: r.f64(),
                };
                (id, s)
            })
            .collect();
        Ok(Self { step, last, states })
    }
}

impl CommandsMsg {
    const HEAD: usize = 4 + 8 + 4;

    /// The message's bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(Self::HEAD + self.commands.len() * COMMAND_BYTES);
        out.extend_from_slice(COMMANDS_MAGIC);
        out.extend_from_slice(&self.step.to_le_bytes());
        out.extend_from_slice(&(self.commands.len() as u32).to_le_bytes());
        for c in &self.commands {
            out.extend_from_slice(&c.step.to_le_bytes());
            out.extend_from_slice(&c.robot.to_le_bytes());
            out.extend_from_slice(&c.mode.to_le_bytes());
            put_f64s(
                &mut out,
                &[
                    c.v_d, c.w_d, c.r_v, c.r_w, c.tau_l, c.tau_a, c.m_hat, c.i_hat,
                ],
            );
            out.extend_from_slice(&c.parent_age.to_le_bytes());
            out.extend_from_slice(&c.link_fate.to_le_bytes());
        }
        out
    }

    /// The message in `bytes`.
    pub fn decode(bytes: &[u8]) -> Result<Self, WireError> {
        let count = check(
            bytes,
            "commands",
            *COMMANDS_MAGIC,
            Self::HEAD,
            COMMAND_BYTES,
        )?;
        let mut r = Reader { bytes, at: 4 };
        let step = r.u64();
        r.at = Self::HEAD;
        let commands = (0..count)
            .map(|_| Command {
                step: r.u64(),
                robot: r.u32(),
                mode: r.u32(),
                v_d: r.f64(),
                w_d: r.f64(),
                r_v: r.f64(),
                r_w: r.f64(),
                tau_l: r.f64(),
                tau_a: r.f64(),
                m_hat: r.f64(),
                i_hat: r.f64(),
                parent_age: r.u64(),
                link_fate: r.u64(),
            })
            .collect();
        Ok(Self { step, commands })
    }
}

#[cfg(test)]
mod tests {
    use super::{CommandsMsg, FailureMsg, StatesMsg, WireError};
    use ipc_types::agents_to_plant::Command;
    use ipc_types::plant_to_agents::RobotState;

    fn odd_state(i: u32) -> RobotState {
        RobotState {
            x: f64::from(i) + 0.1,
            y: -0.0,
            theta: f64::MIN_POSITIVE / 3.0,
            v: f64::NAN,
            w: f64::INFINITY,
            a_v: 1e300,
            a_w: -1e-300,
        }
    }

    fn bits(s: &RobotState) -> [u64; 7] {
        [s.x, s.y, s.theta, s.v, s.w, s.a_v, s.a_w].map(f64::to_bits)
    }

    #[test]
    fn states_round_trip_bit_for_bit() {
        let m = StatesMsg {
            step: 123_456_789_012,
            last: true,
            states: vec![(0, odd_state(0)), (7, odd_state(7))],
        };
        let back = StatesMsg::decode(&m.encode()).unwrap();
        assert_eq!((back.step, back.last), (m.step, m.last));
        for (a, b) in m.states.iter().zip(&back.states) {
            assert_eq!((a.0, bits(&a.1)), (b.0, bits(&b.1)));
        }
        assert_eq!(m.encode().len(), 17 + 2 * super::STATE_BYTES);
    }

    #[test]
    fn commands_round_trip_bit_for_bit() {
        let c = Command {
            step: 9,
            robot: 3,
            mode: 2,
            v_d: 0.1,
            w_d: -0.0,
            r_v: 1e-310,
            r_w: 2.5,
            tau_l: -3.0,
            tau_a: 4.0,
            m_hat: 15.0,
            i_hat: 3000.0,
            parent_age: 40,
            link_fate: u64::MAX,
        };
        let m = CommandsMsg {
            step: 9,
            commands: vec![c, Command::idle(9, 4)],
        };
        let back = CommandsMsg::decode(&m.encode()).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.commands[0].w_d.to_bits(), (-0.0f64).to_bits());
    }

    #[test]
    fn a_failure_round_trips_and_is_no_commands_message() {
        let f = FailureMsg {
            step: 523,
            message: "the agent process of robot 2 was killed by signal 9 (SIGKILL)".into(),
        };
        let bytes = f.encode();
        assert_eq!(FailureMsg::decode(&bytes), Ok(f));
        assert_eq!(
            CommandsMsg::decode(&bytes),
            Err(WireError::Magic("commands"))
        );
        let mut cut = bytes.clone();
        cut.pop();
        assert!(matches!(
            FailureMsg::decode(&cut),
            Err(WireError::Length { .. })
        ));
    }

    #[test]
    fn truncated_or_foreign_messages_are_refused() {
        let m = StatesMsg {
            step: 1,
            last: false,
            states: vec![(1, RobotState::default())],
        };
        let mut b = m.encode();
        b.pop();
        assert!(matches!(
            StatesMsg::decode(&b),
            Err(WireError::Length { .. })
        ));
        assert_eq!(
            CommandsMsg::decode(&m.encode()),
            Err(WireError::Magic("commands"))
        );
        assert_eq!(StatesMsg::decode(b"FM"), Err(WireError::Magic("states")));
    }
}
