//! `log.mcap`: the run as a Foxglove recording, written by the Foxglove SDK's MCAP writer with
//! the channels and protobuf schemas of the live view ([`crate::record::foxglove`]), one message
//! per channel per kept step at `log_time` = `step * dt` (so the same log gives the same
//! bytes). The scene carries the reference path in its first message and then once per
//! simulated second (an entity stays until replaced; every step would multiply the file).

use super::{EncodeError, Sink};
use crate::record::foxglove::{Channels, SceneInfo};
use crate::record::log::{LogHeader, StepRecord};
use foxglove::{Context, McapWriteOptions, McapWriter, McapWriterHandle};
use std::io::{Seek, Write};
use std::sync::Arc;

/// Writes the MCAP recording.
pub struct McapSink<W: Write + Seek + Send + 'static> {
    /// Binds the channels to the writer.
    _ctx: Arc<Context>,
    writer: McapWriterHandle<W>,
    channels: Channels,
    /// Steps per simulated second (at least 1).
    second: u64,
    /// The next step whose scene carries the reference path.
    next_reference: u64,
    messages: u64,
}

impl<W: Write + Seek + Send + 'static> McapSink<W> {
    /// Starts a recording on `out` with every channel of a run with `header`'s robots.
    pub fn new(out: W, header: &LogHeader, info: SceneInfo) -> Result<Self, EncodeError> {
        let ctx = Context::new();
        let writer = McapWriter::with_options(McapWriteOptions::new().compression(None))
            .context(&ctx)
            .create(out)?;
        let channels = Channels::new(&ctx, header, info);
        Ok(Self {
            _ctx: ctx,
            writer,
            channels,
            second: ((1.0 / header.dt).round() as u64).max(1),
            next_reference: 0,
            messages: 0,
        })
    }
}

impl<W: Write + Seek + Send + 'static> Sink for McapSink<W> {
    fn record(&mut self, rec: &StepRecord) -> Result<(), EncodeError> {
        let with_reference = rec.step >= self.next_reference;
        if with_reference {
            self.next_reference = (rec.step / self.second + 1) * self.second;
        }
        self.messages += self.channels.log(rec, with_reference);
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<u64, EncodeError> {
        let out = self.writer.close()?;
        super::flush(out)?;
        Ok(self.messages)
    }
}
