//! The well-known channels of a recording: the [`SceneStream`] as the recorder's
//! [`Derived`] source. Log time = the joint state's receive time (the file's log time of
//! every channel), publish time = its `header.stamp_ns`.

use super::scene::{Emitted, SceneStream, WellKnown};
use hfpc_record::{BusRef, Derived, DerivedChannel, DerivedMessage};

/// The scene of a deployment, written into its recording.
#[derive(Debug)]
pub struct RecordedScene {
    root: String,
    scene: SceneStream,
    buf: Vec<Emitted>,
}

impl RecordedScene {
    /// The well-known channels under `root` from `scene`.
    pub fn new(root: &str, scene: SceneStream) -> RecordedScene {
        RecordedScene {
            root: root.to_string(),
            scene,
            buf: Vec::new(),
        }
    }
}

impl Derived for RecordedScene {
    fn channels(&self) -> Vec<DerivedChannel> {
        WellKnown::ALL
            .iter()
            .map(|k| DerivedChannel {
                topic: k.topic(&self.root),
                schema_name: k.schema_name().to_string(),
                schema_encoding: "jsonschema".into(),
                schema: k.schema(),
                message_encoding: "json".into(),
            })
            .collect()
    }

    fn on_message(&mut self, msg: BusRef<'_>, log_time_ns: u64, out: &mut Vec<DerivedMessage>) {
        let publish = msg.header().stamp_ns;
        self.buf.clear();
        self.scene.on_message(msg, log_time_ns, &mut self.buf);
        out.extend(self.buf.drain(..).map(|e| DerivedMessage {
            channel: e.kind.index(),
            log_time_ns: e.time_ns,
            publish_time_ns: publish,
            data: e.data,
        }));
    }
}
