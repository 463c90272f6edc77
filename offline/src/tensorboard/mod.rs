//! TensorBoard event files: [`EventWriter`] writes scalars, text and hparams as TensorFlow
//! records, and [`mirror`] turns a run's JSON lines into them (live from the supervise loop, or
//! afresh with `launcher tb RUN`).
//!
//! Why an own writer (measured in the team's observability notes, §1): `tboard` needs protoc and
//! is idle since 2024; `tensorboard-rs` is idle since 2022, sits on protobuf 2.x and leaves text
//! and hparams `unimplemented!()`. The format is small: a record is
//! `u64 LE length | u32 LE masked crc32c(length) | data | u32 LE masked crc32c(data)`, data an
//! `Event` protobuf, here encoded by `prost`'s derive (`proto.rs`) with `crc32c` for the checksum.

pub mod mirror;
mod proto;

use prost::Message;
use proto::{
    Event, EventWhat, Experiment, HParamInfo, HParamsData, HParamsPluginData, MetricInfo,
    MetricName, PluginData, ProtoValue, ProtoValueKind, SessionEndInfo, SessionStartInfo, Summary,
    SummaryMetadata, SummaryValue, SummaryValueKind, TensorDim, TensorProto, TensorShape,
};
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// The version string of the first event; TensorBoard reads `brain.Event:2` files.
const FILE_VERSION: &str = "brain.Event:2";

/// Masked CRC-32C of TensorFlow's record format: the checksum rotated right by 15 bits plus a
/// constant, so a CRC of data that contains CRCs stays well distributed.
fn masked_crc32c(data: &[u8]) -> u32 {
    let c = crc32c::crc32c(data);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// One TensorFlow record around `data`.
fn frame(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc32c(data).to_le_bytes());
    out
}

/// The conventional event file name, `events.out.tfevents.<secs>.<host>.<pid>`. TensorBoard only
/// needs `tfevents` in it; the rest keeps files of several writers apart and sorted by start.
pub fn event_file_name(unix_secs: u64) -> String {
    format!(
        "events.out.tfevents.{unix_secs}.{}.{}",
        hostname(),
        std::process::id()
    )
}

fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most `buf.len()` bytes into our buffer.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    let name: String = String::from_utf8_lossy(&buf[..end])
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '_')
        .collect();
    if rc != 0 || name.is_empty() {
        "localhost".into()
    } else {
        name
    }
}

/// A hyperparameter's value (`google.protobuf.Value` in the hparams plugin).
#[derive(Debug, Clone, PartialEq)]
pub enum HParam {
    /// A number (TensorBoard's DATA_TYPE_FLOAT64).
    Number(f64),
    /// Text (DATA_TYPE_STRING).
    Text(String),
    /// A flag (DATA_TYPE_BOOL).
    Bool(bool),
}

impl HParam {
    fn data_type(&self) -> i32 {
        match self {
            HParam::Text(_) => 1,
            HParam::Bool(_) => 2,
            HParam::Number(_) => 3,
        }
    }

    fn to_proto(&self) -> ProtoValue {
        ProtoValue {
            kind: Some(match self {
                HParam::Number(x) => ProtoValueKind::Number(*x),
                HParam::Text(s) => ProtoValueKind::Text(s.clone()),
                HParam::Bool(b) => ProtoValueKind::Bool(*b),
            }),
        }
    }
}

/// How a session (a run) ended, for the hparams table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionStatus {
    /// Ended normally.
    Success,
    /// Failed (the learner crashed, a stop deadline passed).
    Failure,
}

/// Appends TensorBoard events to one event file through a buffer; [`EventWriter::flush`] makes
/// them visible to a live TensorBoard.
#[derive(Debug)]
pub struct EventWriter {
    out: BufWriter<File>,
    path: PathBuf,
}

impl EventWriter {
    /// Creates (truncates) `path` and writes the file-version event.
    pub fn create(path: &Path) -> io::Result<Self> {
        let mut w = Self {
            out: BufWriter::new(File::create(path)?),
            path: path.to_path_buf(),
        };
        w.event(unix_now(), 0, EventWhat::FileVersion(FILE_VERSION.into()))?;
        Ok(w)
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn event(&mut self, wall_time: f64, step: i64, what: EventWhat) -> io::Result<()> {
        let e = Event {
            wall_time,
            step,
            what: Some(what),
        };
        self.out.write_all(&frame(&e.encode_to_vec()))
    }

    fn summary(&mut self, wall_time: f64, step: i64, value: Vec<SummaryValue>) -> io::Result<()> {
        self.event(wall_time, step, EventWhat::Summary(Summary { value }))
    }

    /// Scalars at one step (one event holding every value).
    pub fn scalars(
        &mut self,
        wall_time: f64,
        step: i64,
        values: &[(String, f32)],
    ) -> io::Result<()> {
        let value = values
            .iter()
            .map(|(tag, v)| SummaryValue {
                tag: tag.clone(),
                metadata: None,
                value: Some(SummaryValueKind::SimpleValue(*v)),
            })
            .collect();
        self.summary(wall_time, step, value)
    }

    /// A text summary (markdown), as the text plugin reads it: one DT_STRING tensor of shape [1].
    pub fn text(&mut self, wall_time: f64, step: i64, tag: &str, markdown: &str) -> io::Result<()> {
        let value = SummaryValue {
            tag: tag.into(),
            metadata: Some(plugin_metadata("text", Vec::new())),
            value: Some(SummaryValueKind::Tensor(TensorProto {
                dtype: proto::DT_STRING,
                tensor_shape: Some(TensorShape {
                    dim: vec![TensorDim { size: 1 }],
                }),
                string_val: vec![markdown.as_bytes().to_vec()],
            })),
        };
        self.summary(wall_time, step, vec![value])
    }

    /// The hparams of this session and the metric tags its table shows: the experiment and the
    /// session start, as PyTorch's `add_hparams` writes them (values with metadata only).
    pub fn hparams_start(
        &mut self,
        wall_time: f64,
        hparams: &[(String, HParam)],
        metric_tags: &[&str],
    ) -> io::Result<()> {
        let experiment = Experiment {
            hparam_infos: hparams
                .iter()
                .map(|(name, v)| HParamInfo {
                    name: name.clone(),
                    r#type: v.data_type(),
                })
                .collect(),
            metric_infos: metric_tags
                .iter()
                .map(|t| MetricInfo {
                    name: Some(MetricName {
                        group: String::new(),
                        tag: (*t).into(),
                    }),
                })
                .collect(),
        };
        let start = SessionStartInfo {
            hparams: hparams
                .iter()
                .map(|(n, v)| (n.clone(), v.to_proto()))
                .collect(),
            start_time_secs: wall_time,
        };
        self.hparams_value(
            wall_time,
            "_hparams_/experiment",
            HParamsData::Experiment(experiment),
        )?;
        self.hparams_value(
            wall_time,
            "_hparams_/session_start_info",
            HParamsData::SessionStartInfo(start),
        )
    }

    /// The end of this session.
    pub fn hparams_end(&mut self, wall_time: f64, status: SessionStatus) -> io::Result<()> {
        let end = SessionEndInfo {
            status: match status {
                SessionStatus::Success => 1,
                SessionStatus::Failure => 2,
            },
            end_time_secs: wall_time,
        };
        self.hparams_value(
            wall_time,
            "_hparams_/session_end_info",
            HParamsData::SessionEndInfo(end),
        )
    }

    fn hparams_value(&mut self, wall_time: f64, tag: &str, data: HParamsData) -> io::Result<()> {
        let content = HParamsPluginData {
            version: 0,
            data: Some(data),
        }
        .encode_to_vec();
        let value = SummaryValue {
            tag: tag.into(),
            metadata: Some(plugin_metadata("hparams", content)),
            value: None,
        };
        self.summary(wall_time, 0, vec![value])
    }

    /// Writes the buffer out to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// Flushes and fsyncs the file (before it is renamed into place).
    pub fn sync(&mut self) -> io::Result<()> {
        self.out.flush()?;
        self.out.get_ref().sync_all()
    }
}

fn plugin_metadata(plugin: &str, content: Vec<u8>) -> SummaryMetadata {
    SummaryMetadata {
        plugin_data: Some(PluginData {
            plugin_name: plugin.into(),
            content,
        }),
    }
}

/// Seconds since the Unix epoch.
pub(crate) fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Splits a file into its records, checking both masked CRCs of each.
    fn records(bytes: &[u8]) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        let mut i = 0;
        while i < bytes.len() {
            let len_bytes = &bytes[i..i + 8];
            let len = u64::from_le_bytes(len_bytes.try_into().unwrap()) as usize;
            let crc_len = u32::from_le_bytes(bytes[i + 8..i + 12].try_into().unwrap());
            assert_eq!(crc_len, masked_crc32c(len_bytes));
            let data = &bytes[i + 12..i + 12 + len];
            let crc_data =
                u32::from_le_bytes(bytes[i + 12 + len..i + 16 + len].try_into().unwrap());
            assert_eq!(crc_data, masked_crc32c(data));
            out.push(data.to_vec());
            i += 16 + len;
        }
        out
    }

    #[test]
    fn masked_crc_matches_tensorflows_definition() {
        // CRC-32C("123456789") = 0xE3069283 (the standard check value); the masked value is what
        // tensorboard 2.21's `masked_crc32c` returns for the same bytes.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(masked_crc32c(b"123456789"), 0xc78a_b0e5);
    }

    #[test]
    fn a_scalar_event_is_framed_and_encoded_byte_for_byte_as_tensorflow_does() {
        // Golden bytes from the tensorboard 2.21 Python package:
        // event_pb2.Event(wall_time=1.5, step=7, summary=summary_pb2.Summary(value=[
        //   summary_pb2.Summary.Value(tag="losses/loss", simple_value=0.25)])), framed with
        // tensorboard.compat.tensorflow_stub's masked_crc32c.
        let e = Event {
            wall_time: 1.5,
            step: 7,
            what: Some(EventWhat::Summary(Summary {
                value: vec![SummaryValue {
                    tag: "losses/loss".into(),
                    metadata: None,
                    value: Some(SummaryValueKind::SimpleValue(0.25)),
                }],
            })),
        };
        let data = e.encode_to_vec();
        assert_eq!(hex(&data), GOLDEN_EVENT);
        assert_eq!(hex(&frame(&data)), GOLDEN_RECORD);
    }

    const GOLDEN_EVENT: &str = "09000000000000f83f10072a140a120a0b6c6f737365732f6c6f7373150000803e";
    const GOLDEN_RECORD: &str =
        "2100000000000000017becf609000000000000f83f10072a140a120a0b6c6f737365732f6c6f7373150000803eaec61040";

    fn hex(b: &[u8]) -> String {
        b.iter().map(|x| format!("{x:02x}")).collect()
    }

    #[test]
    fn a_file_holds_the_version_then_scalars_text_and_hparams_in_order() {
        let dir = std::env::temp_dir().join(format!("nf-tb-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(event_file_name(1));
        assert!(path
            .file_name()
            .unwrap()
            .to_string_lossy()
            .contains("tfevents"));
        let mut w = EventWriter::create(&path).unwrap();
        w.scalars(2.0, 100, &[("a/x".into(), 1.0), ("a/y".into(), -2.5)])
            .unwrap();
        w.text(2.0, 0, "config", "```toml\nx = 1\n```").unwrap();
        w.hparams_start(
            2.0,
            &[
                ("lr".into(), HParam::Number(3e-4)),
                ("algo".into(), HParam::Text("dqn".into())),
            ],
            &["eval/success_rate"],
        )
        .unwrap();
        w.hparams_end(3.0, SessionStatus::Success).unwrap();
        w.sync().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let events: Vec<Event> = records(&bytes)
            .iter()
            .map(|d| Event::decode(d.as_slice()).unwrap())
            .collect();
        assert_eq!(events.len(), 6);
        assert_eq!(
            events[0].what,
            Some(EventWhat::FileVersion("brain.Event:2".into()))
        );
        let values = |e: &Event| match &e.what {
            Some(EventWhat::Summary(s)) => s.value.clone(),
            other => panic!("not a summary: {other:?}"),
        };
        let v = values(&events[1]);
        assert_eq!(events[1].step, 100);
        assert_eq!(
            v.iter()
                .map(|v| (v.tag.as_str(), v.value.clone()))
                .collect::<Vec<_>>(),
            vec![
                ("a/x", Some(SummaryValueKind::SimpleValue(1.0))),
                ("a/y", Some(SummaryValueKind::SimpleValue(-2.5)))
            ]
        );
        let t = &values(&events[2])[0];
        assert_eq!(
            t.metadata
                .as_ref()
                .unwrap()
                .plugin_data
                .as_ref()
                .unwrap()
                .plugin_name,
            "text"
        );
        match &t.value {
            Some(SummaryValueKind::Tensor(tp)) => {
                assert_eq!(tp.dtype, proto::DT_STRING);
                assert_eq!(tp.string_val, vec![b"```toml\nx = 1\n```".to_vec()]);
            }
            other => panic!("text is not a tensor: {other:?}"),
        }
        let hp = |e: &Event| {
            let v = &values(e)[0];
            let pd = v.metadata.as_ref().unwrap().plugin_data.as_ref().unwrap();
            assert_eq!(pd.plugin_name, "hparams");
            assert!(v.value.is_none());
            (
                v.tag.clone(),
                HParamsPluginData::decode(pd.content.as_slice()).unwrap(),
            )
        };
        let (tag, exp) = hp(&events[3]);
        assert_eq!(tag, "_hparams_/experiment");
        match exp.data {
            Some(HParamsData::Experiment(x)) => {
                assert_eq!(x.hparam_infos.len(), 2);
                assert_eq!(
                    (x.hparam_infos[0].name.as_str(), x.hparam_infos[0].r#type),
                    ("lr", 3)
                );
                assert_eq!(x.hparam_infos[1].r#type, 1);
                assert_eq!(
                    x.metric_infos[0].name.as_ref().unwrap().tag,
                    "eval/success_rate"
                );
            }
            other => panic!("{other:?}"),
        }
        let (tag, start) = hp(&events[4]);
        assert_eq!(tag, "_hparams_/session_start_info");
        match start.data {
            Some(HParamsData::SessionStartInfo(s)) => {
                assert_eq!(
                    s.hparams["algo"].kind,
                    Some(ProtoValueKind::Text("dqn".into()))
                );
                assert_eq!(s.hparams["lr"].kind, Some(ProtoValueKind::Number(3e-4)));
            }
            other => panic!("{other:?}"),
        }
        let (tag, end) = hp(&events[5]);
        assert_eq!(tag, "_hparams_/session_end_info");
        assert!(matches!(
            end.data,
            Some(HParamsData::SessionEndInfo(SessionEndInfo {
                status: 1,
                ..
            }))
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
