//! A rosbag2 bag writer: a directory holding `<name>_0.mcap` and `metadata.yaml`, as `ros2 bag record -s
//! mcap` writes them, so `ros2 bag info`, `ros2 bag play` and Foxglove open it.
//!
//! MCAP layout: profile `ros2`; one schema per type (name `pkg/msg/Type`, encoding `ros2msg`, data =
//! [`crate::definitions::full_definition`]); one channel per topic (message encoding `cdr`, metadata
//! `offered_qos_profiles`); messages are CDR little-endian with the 4-byte encapsulation header
//! (`00 01 00 00`), log time = publish time = the given stamp (ns since the epoch); a metadata record
//! `rosbag2` with `serialized_metadata`, the same YAML as `metadata.yaml` (version 9).

use crate::definitions::{full_definition, UnknownType};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use trocar_msgs::RosMessage;

/// Anything that stops a bag from being written.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: MCAP: {message}")]
    Mcap { path: PathBuf, message: String },
    #[error(transparent)]
    Definition(#[from] UnknownType),
    #[error("CDR serialization of a {type_name}: {message}")]
    Cdr { type_name: String, message: String },
    #[error("topic '{0}' was not added to the bag")]
    UnknownTopic(String),
}

/// The QoS a topic was offered with (written into the bag for `ros2 bag play`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BagQos {
    pub transient_local: bool,
    pub depth: u32,
}

impl BagQos {
    pub const RELIABLE: BagQos = BagQos {
        transient_local: false,
        depth: 10,
    };
    pub const LATCHED: BagQos = BagQos {
        transient_local: true,
        depth: 1,
    };

    fn yaml(&self, indent: &str) -> String {
        format!(
            "{i}- history: keep_last\n{i}  depth: {d}\n{i}  reliability: reliable\n{i}  durability: {dur}\n\
             {i}  deadline:\n{i}    sec: 9223372036\n{i}    nsec: 854775807\n\
             {i}  lifespan:\n{i}    sec: 9223372036\n{i}    nsec: 854775807\n\
             {i}  liveliness: automatic\n\
             {i}  liveliness_lease_duration:\n{i}    sec: 9223372036\n{i}    nsec: 854775807\n\
             {i}  avoid_ros_namespace_conventions: false",
            i = indent,
            d = self.depth,
            dur = if self.transient_local {
                "transient_local"
            } else {
                "volatile"
            }
        )
    }
}

struct Topic {
    channel: u16,
    type_name: String,
    qos: BagQos,
    count: u64,
    sequence: u32,
}

/// An open bag. Call [`BagWriter::finish`]; a bag dropped unfinished has no index or metadata.
pub struct BagWriter {
    dir: PathBuf,
    file: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    schemas: BTreeMap<String, u16>,
    topics: BTreeMap<String, Topic>,
    start: u64,
    end: u64,
}

/// CDR little-endian with the encapsulation header, as on the wire and in rosbag2.
pub fn to_cdr<M: RosMessage + Serialize>(msg: &M) -> Result<Vec<u8>, BagError> {
    let body =
        cdr_encoding::to_vec::<M, byteorder::LittleEndian>(msg).map_err(|e| BagError::Cdr {
            type_name: M::TYPE_NAME.to_string(),
            message: e.to_string(),
        })?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&[0, 1, 0, 0]);
    out.extend_from_slice(&body);
    Ok(out)
}

impl BagWriter {
    /// Create the bag directory `dir` (must not exist yet, like `ros2 bag record -o`).
    pub fn create(dir: &Path) -> Result<BagWriter, BagError> {
        let io = |source| BagError::Io {
            path: dir.to_path_buf(),
            source,
        };
        if let Some(parent) = dir.parent() {
            std::fs::create_dir_all(parent).map_err(io)?;
        }
        std::fs::create_dir(dir).map_err(io)?;
        let stem = dir
            .file_name()
            .map_or_else(|| "bag".to_string(), |s| s.to_string_lossy().into_owned());
        let file = dir.join(format!("{stem}_0.mcap"));
        let f = File::create(&file).map_err(|source| BagError::Io {
            path: file.clone(),
            source,
        })?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("trocar-node ", env!("CARGO_PKG_VERSION")))
            .compression(None)
            .create(BufWriter::new(f))
            .map_err(|e| BagError::Mcap {
                path: file.clone(),
                message: e.to_string(),
            })?;
        Ok(BagWriter {
            dir: dir.to_path_buf(),
            file,
            writer,
            schemas: BTreeMap::new(),
            topics: BTreeMap::new(),
            start: u64::MAX,
            end: 0,
        })
    }

    fn mcap_err(&self, e: mcap::McapError) -> BagError {
        BagError::Mcap {
            path: self.file.clone(),
            message: e.to_string(),
        }
    }

    /// Add a topic of type `M` (idempotent for the same topic).
    pub fn add_topic<M: RosMessage>(&mut self, topic: &str, qos: BagQos) -> Result<(), BagError> {
        self.add_topic_typed(topic, M::TYPE_NAME, qos)
    }

    /// Add a topic by type name (e.g. an action part `pkg/action/Name_Goal`).
    pub fn add_topic_typed(
        &mut self,
        topic: &str,
        type_name: &str,
        qos: BagQos,
    ) -> Result<(), BagError> {
        if self.topics.contains_key(topic) {
            return Ok(());
        }
        let schema = match self.schemas.get(type_name) {
            Some(&id) => id,
            None => {
                let def = full_definition(type_name)?;
                let id = self
                    .writer
                    .add_schema(type_name, "ros2msg", def.as_bytes())
                    .map_err(|e| self.mcap_err(e))?;
                self.schemas.insert(type_name.to_string(), id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_string(), qos.yaml(""));
        let channel = self
            .writer
            .add_channel(schema, topic, "cdr", &meta)
            .map_err(|e| self.mcap_err(e))?;
        self.topics.insert(
            topic.to_string(),
            Topic {
                channel,
                type_name: type_name.to_string(),
                qos,
                count: 0,
                sequence: 0,
            },
        );
        Ok(())
    }

    /// Write one message at `stamp_ns` (ns since the epoch).
    pub fn write<M: RosMessage + Serialize>(
        &mut self,
        topic: &str,
        stamp_ns: u64,
        msg: &M,
    ) -> Result<(), BagError> {
        let data = to_cdr(msg)?;
        let t = self
            .topics
            .get_mut(topic)
            .ok_or_else(|| BagError::UnknownTopic(topic.to_string()))?;
        let header = mcap::records::MessageHeader {
            channel_id: t.channel,
            sequence: t.sequence,
            log_time: stamp_ns,
            publish_time: stamp_ns,
        };
        t.sequence = t.sequence.wrapping_add(1);
        t.count += 1;
        self.start = self.start.min(stamp_ns);
        self.end = self.end.max(stamp_ns);
        let file = self.file.clone();
        self.writer
            .write_to_known_channel(&header, &data)
            .map_err(|e| BagError::Mcap {
                path: file,
                message: e.to_string(),
            })
    }

    /// The rosbag2 metadata (`rosbag2_bagfile_information` body, version 9).
    fn metadata(&self, top_level: bool) -> String {
        let (start, duration) = if self.start == u64::MAX {
            (0, 0)
        } else {
            (self.start, self.end - self.start)
        };
        let count: u64 = self.topics.values().map(|t| t.count).sum();
        let file = self
            .file
            .file_name()
            .map_or_else(String::new, |f| f.to_string_lossy().into_owned());
        let i = if top_level { "  " } else { "" };
        let mut s = String::new();
        if top_level {
            s.push_str("rosbag2_bagfile_information:\n");
        }
        s.push_str(&format!(
            "{i}version: 9\n{i}storage_identifier: mcap\n{i}duration:\n{i}  nanoseconds: {duration}\n\
             {i}starting_time:\n{i}  nanoseconds_since_epoch: {start}\n{i}message_count: {count}\n\
             {i}topics_with_message_count:\n"
        ));
        for (name, t) in &self.topics {
            s.push_str(&format!(
                "{i}  - topic_metadata:\n{i}      name: {name}\n{i}      type: {ty}\n\
                 {i}      serialization_format: cdr\n{i}      offered_qos_profiles:\n{qos}\n\
                 {i}      type_description_hash: \"\"\n{i}    message_count: {c}\n",
                ty = t.type_name,
                qos = t.qos.yaml(&format!("{i}        ")),
                c = t.count
            ));
        }
        s.push_str(&format!(
            "{i}compression_format: \"\"\n{i}compression_mode: \"\"\n{i}relative_file_paths:\n{i}  - {file}\n\
             {i}files:\n{i}  - path: {file}\n{i}    starting_time:\n{i}      nanoseconds_since_epoch: {start}\n\
             {i}    duration:\n{i}      nanoseconds: {duration}\n{i}    message_count: {count}\n\
             {i}custom_data: ~\n{i}ros_distro: jazzy\n"
        ));
        s
    }

    /// Write the index, the rosbag2 metadata record and `metadata.yaml`; returns the bag directory.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        let mut md = BTreeMap::new();
        md.insert("serialized_metadata".to_string(), self.metadata(false));
        let record = mcap::records::Metadata {
            name: "rosbag2".to_string(),
            metadata: md,
        };
        self.writer
            .write_metadata(&record)
            .map_err(|e| self.mcap_err(e))?;
        self.writer.finish().map_err(|e| self.mcap_err(e))?;
        let yaml = self.dir.join("metadata.yaml");
        std::fs::write(&yaml, self.metadata(true)).map_err(|source| BagError::Io {
            path: yaml.clone(),
            source,
        })?;
        Ok(self.dir.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trocar_msgs::builtin_interfaces::Time;
    use trocar_msgs::geometry_msgs::{Point, Pose, PoseArray};
    use trocar_msgs::std_msgs::Header;

    #[test]
    fn writes_a_readable_mcap_with_metadata() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("run1");
        let mut bag = BagWriter::create(&dir).unwrap();
        bag.add_topic::<PoseArray>("/a/poses", BagQos::RELIABLE)
            .unwrap();
        let msg = PoseArray {
            header: Header::new(Time::new(3, 4), "world"),
            poses: vec![Pose {
                position: Point::new(1.0, 2.0, 3.0),
                ..Default::default()
            }],
        };
        bag.write("/a/poses", 1_000, &msg).unwrap();
        bag.write("/a/poses", 3_000, &msg).unwrap();
        assert!(matches!(
            bag.write("/nope", 1, &msg),
            Err(BagError::UnknownTopic(_))
        ));
        let out = bag.finish().unwrap();
        let meta = std::fs::read_to_string(out.join("metadata.yaml")).unwrap();
        let v: serde_yaml::Value = serde_yaml::from_str(&meta).unwrap();
        let info = &v["rosbag2_bagfile_information"];
        assert_eq!(info["message_count"].as_u64(), Some(2));
        assert_eq!(info["duration"]["nanoseconds"].as_u64(), Some(2000));
        assert_eq!(
            info["topics_with_message_count"][0]["topic_metadata"]["type"].as_str(),
            Some("geometry_msgs/msg/PoseArray")
        );
        assert_eq!(info["files"][0]["path"].as_str(), Some("run1_0.mcap"));
        let bytes = std::fs::read(out.join("run1_0.mcap")).unwrap();
        assert!(bytes.starts_with(b"\x89MCAP0\r\n"));
        // The CDR payload is inside, after the encapsulation header.
        let cdr = to_cdr(&msg).unwrap();
        assert!(bytes.windows(cdr.len()).any(|w| w == cdr.as_slice()));
    }
}
