//! A live view of the robot in Foxglove: the recorder's messages served
//! over Foxglove's WebSocket protocol (the `foxglove` crate's server, on its
//! own tokio runtime), one channel per recorded topic with the same schema,
//! so Foxglove Studio connected to `ws://ADDR` shows what a recording of the
//! run would show, as it happens.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;

use ::foxglove::{
    ChannelBuilder, Context, PartialMetadata, RawChannel, WebSocketServer, WebSocketServerHandle,
};

use super::{ChannelInfo, LiveSink};
use crate::error::{Result, RobotIoError};

/// A running Foxglove WebSocket server with the run's channels.
pub struct FoxgloveLive {
    ctx: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    channels: BTreeMap<String, Arc<RawChannel>>,
    addr: SocketAddr,
}

impl FoxgloveLive {
    /// Serves on `addr` (port 0: any free port; see [`FoxgloveLive::addr`]).
    pub fn start(addr: SocketAddr) -> Result<Self> {
        let ctx = Context::new();
        let err = |e: ::foxglove::FoxgloveError| {
            RobotIoError::malformed(
                std::path::Path::new(&addr.to_string()),
                format!("Foxglove WebSocket server: {e}"),
            )
        };
        let server = WebSocketServer::new()
            .name("sheepdog")
            .bind(addr.ip().to_string(), addr.port())
            .context(&ctx)
            .start_blocking()
            .map_err(err)?;
        let addr = SocketAddr::new(addr.ip(), server.port());
        tracing::info!(%addr, "Foxglove live view serving");
        Ok(Self {
            ctx,
            server: Some(server),
            channels: BTreeMap::new(),
            addr,
        })
    }

    /// The address the server listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    fn channel(&mut self, c: &ChannelInfo) -> Option<Arc<RawChannel>> {
        if let Some(ch) = self.channels.get(&c.topic) {
            return Some(ch.clone());
        }
        let schema = ::foxglove::Schema::new(
            c.schema_name.clone(),
            c.schema_encoding.clone(),
            c.schema_data.clone(),
        );
        match ChannelBuilder::new(c.topic.clone())
            .context(&self.ctx)
            .message_encoding(c.message_encoding.clone())
            .schema(schema)
            .build_raw()
        {
            Ok(ch) => {
                self.channels.insert(c.topic.clone(), ch.clone());
                Some(ch)
            }
            Err(e) => {
                tracing::warn!(topic = %c.topic, "live view: channel refused: {e}");
                None
            }
        }
    }
}

impl LiveSink for FoxgloveLive {
    fn publish(&mut self, channel: &ChannelInfo, log_time_ns: u64, data: &[u8]) {
        if let Some(ch) = self.channel(channel) {
            ch.log_with_meta(
                data,
                PartialMetadata {
                    log_time: Some(log_time_ns),
                },
            );
        }
    }
}

impl Drop for FoxgloveLive {
    fn drop(&mut self) {
        if let Some(s) = self.server.take() {
            // the shutdown handle is dropped: the server stops in the background
            drop(s.stop());
        }
    }
}
