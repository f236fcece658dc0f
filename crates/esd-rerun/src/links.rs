//! Links to the frame (docs/design.md#rerun-layout, "Catalog"): the worst frames across a
//! catalog's recordings, read from each `.rrd`'s own properties (its recording id, its
//! procedure, the `worst` group), each as a viewer URL that opens that recording at that frame
//! (`#when=frame@N`) through the data server. A dataset's entry id is new at every start of the
//! server, so the links are made by the running catalog, not by `merge`.

use std::collections::BTreeMap;
use std::io::BufReader;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use re_log_encoding::DecoderApp;
use re_protos::cloud::v1alpha1::rerun_cloud_service_client::RerunCloudServiceClient;
use re_protos::cloud::v1alpha1::{EntryFilter, EntryKind, FindEntriesRequest};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::sdk::external::arrow::array::{Array, AsArray};
use crate::sdk::external::arrow::datatypes::{DataType, Float64Type};
use crate::sdk::external::re_uri;
use crate::sdk::log::{Chunk, LogMsg};

/// A catalog entry's id (a dataset's).
pub use crate::sdk::external::re_log_types::EntryId;
use esd_core::metrics::{Metric, paper_metrics, severity_order};
use esd_report::export::Export;
use esd_report::table::{TableModel, fmt};

/// The entity of a property group (`send_property`'s).
const PROPERTIES_PREFIX: &str = "/__properties/";

/// One recording's worst frame by one metric, as its properties name it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorstFrame {
    pub frame: u64,
    /// Since the recording's first frame.
    pub time_s: f64,
    pub value: f64,
}

/// What a catalog needs of one `.rrd`: its id, its procedure and its worst frames.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingWorst {
    pub file: PathBuf,
    /// The recording's id: the catalog's segment id.
    pub recording_id: String,
    /// The procedure's recordings (`property:procedure:recordings`).
    pub recordings: Vec<String>,
    pub worst: BTreeMap<Metric, WorstFrame>,
}

/// Reads `path`'s recording id and its `procedure` and `worst` properties (the last values
/// sent). A file without a recording is an error; one without properties has no worst frame.
pub fn read_recording(path: &Path) -> Result<RecordingWorst> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let bad = |why: String| Error::BadRrd(format!("{}: {why}", path.display()));
    let mut recording_id = None;
    let mut groups: BTreeMap<String, BTreeMap<String, Vec<Value>>> = BTreeMap::new();
    for msg in DecoderApp::decode_lazy(BufReader::new(file)) {
        let msg = msg.map_err(|e| bad(e.to_string()))?;
        let LogMsg::ArrowMsg(store, arrow) = msg else {
            continue;
        };
        if !store.is_recording() {
            continue;
        }
        recording_id.get_or_insert_with(|| store.recording_id().to_string());
        let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| bad(e.to_string()))?;
        let path = chunk.entity_path().to_string();
        let Some(group) = path.strip_prefix(PROPERTIES_PREFIX) else {
            continue;
        };
        let fields = groups.entry(group.to_owned()).or_default();
        for (component, column) in chunk.components().iter() {
            // the last row holds the last value sent
            let list = &column.list_array;
            let Some(row) = (0..list.len()).rev().find(|&i| list.is_valid(i)) else {
                continue;
            };
            fields.insert(component.to_string(), values(list.value(row).as_ref()));
        }
    }
    let recording_id = recording_id.ok_or_else(|| bad("holds no recording".into()))?;
    let field = |group: &str, name: &str| groups.get(group).and_then(|g| g.get(name));
    let number = |group: &str, name: &str| match field(group, name).map(Vec::as_slice) {
        Some([Value::Number(v)]) => Some(*v),
        _ => None,
    };
    let recordings = field("procedure", "recordings")
        .into_iter()
        .flatten()
        .filter_map(|v| match v {
            Value::Text(t) => Some(t.clone()),
            Value::Number(_) => None,
        })
        .collect();
    let mut worst = BTreeMap::new();
    for m in paper_metrics() {
        let key = m.name();
        let (Some(frame), Some(time_s), Some(value)) = (
            number("worst", &format!("{key}_frame")),
            number("worst", &format!("{key}_time_s")),
            number("worst", &format!("{key}_value")),
        ) else {
            continue;
        };
        worst.insert(
            *m,
            WorstFrame {
                frame: frame as u64,
                time_s,
                value,
            },
        );
    }
    Ok(RecordingWorst {
        file: path.to_path_buf(),
        recording_id,
        recordings,
        worst,
    })
}

/// A property's value: the numbers and texts esd-replay sends.
#[derive(Debug, Clone, PartialEq)]
enum Value {
    Number(f64),
    Text(String),
}

fn values(array: &dyn Array) -> Vec<Value> {
    match array.data_type() {
        DataType::Float64 => array
            .as_primitive::<Float64Type>()
            .iter()
            .flatten()
            .map(Value::Number)
            .collect(),
        DataType::Utf8 => array
            .as_string::<i32>()
            .iter()
            .flatten()
            .map(|s| Value::Text(s.to_owned()))
            .collect(),
        _ => Vec::new(),
    }
}

/// The entry id of the dataset `name` on the data server at `addr` (asked over gRPC: the id is
/// new at every start of the server).
pub fn dataset_entry_id(addr: SocketAddr, name: &str) -> Result<EntryId> {
    let failed = |why: String| {
        Error::Program(format!(
            "the catalog server on {addr} does not name its dataset {name:?}: {why}"
        ))
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| failed(e.to_string()))?;
    let entries = runtime.block_on(async {
        // plain HTTP/2 to this machine's server (Rerun's own client would set up TLS for it)
        let channel = tonic::transport::Endpoint::from_shared(format!("http://{addr}"))
            .map_err(|e| failed(e.to_string()))?
            .connect()
            .await
            .map_err(|e| failed(e.to_string()))?;
        RerunCloudServiceClient::new(channel)
            .find_entries(FindEntriesRequest {
                filter: Some(EntryFilter {
                    name: Some(name.to_owned()),
                    entry_kinds: vec![EntryKind::Dataset as i32],
                    ..Default::default()
                }),
            })
            .await
            .map(|r| r.into_inner().entries)
            .map_err(|e| failed(e.message().to_owned()))
    })?;
    let [entry] = entries.as_slice() else {
        return Err(failed(format!("{} entries of that name", entries.len())));
    };
    entry
        .id
        .ok_or_else(|| failed("an entry without an id".into()))?
        .try_into()
        .map_err(|e: re_protos::TypeConversionError| failed(e.to_string()))
}

/// The data server's URL of the dataset (the viewer opens its Segments table).
pub fn dataset_url(addr: SocketAddr, dataset: &EntryId) -> String {
    let origin = re_uri::Origin::from_scheme_and_socket_addr(re_uri::Scheme::RerunHttp, addr);
    re_uri::EntryUri::new(origin, *dataset).to_string()
}

/// The data server's URL of one recording at one frame: the segment, its `frame` timeline's
/// cursor at `frame` (checked by Rerun's own URI parser).
pub fn segment_url(
    catalog_url: &str,
    dataset: &EntryId,
    recording_id: &str,
    frame: u64,
) -> Result<String> {
    let url =
        format!("{catalog_url}/dataset/{dataset}?segment_id={recording_id}#when=frame@{frame}");
    match url.parse::<re_uri::RedapUri>() {
        Ok(re_uri::RedapUri::DatasetData(uri)) => Ok(uri.to_string()),
        Ok(other) => Err(Error::invalid(format!(
            "{url} is read as {other}, not a recording of a dataset"
        ))),
        Err(e) => Err(Error::invalid(format!("{url}: {e}"))),
    }
}

/// One of the catalog's worst frames, with its link.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorstLink {
    pub metric: Metric,
    /// Its place among the recordings' worst frames by `metric` (1: the worst).
    pub rank: usize,
    /// The procedure's recordings, joined by `;` (`merge`'s name of it).
    pub recording: String,
    /// The `.rrd` file it is in.
    pub file: String,
    pub recording_id: String,
    #[serde(flatten)]
    pub worst: WorstFrame,
    /// The web viewer's page, opened at this recording and frame.
    pub link: String,
}

/// The worst frames across a catalog: for each of the paper's metrics, its `per_metric` worst
/// recordings' worst frames, worst first; `link` makes a recording's link at a frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CatalogWorst {
    pub dataset: String,
    pub frames: Vec<WorstLink>,
    /// Recordings whose properties name no worst frame (an older esd-replay, or no metric).
    pub without_properties: Vec<String>,
}

impl CatalogWorst {
    pub fn build(
        dataset: &str,
        recordings: &[RecordingWorst],
        per_metric: usize,
        link: impl Fn(&RecordingWorst, u64) -> Result<String>,
    ) -> Result<CatalogWorst> {
        let mut frames = Vec::new();
        for m in paper_metrics() {
            let mut ranked: Vec<(&RecordingWorst, &WorstFrame)> = recordings
                .iter()
                .filter_map(|r| Some((r, r.worst.get(m)?)))
                .collect();
            ranked.sort_by(|a, b| {
                severity_order(*m, (a.1.value, a.1.frame), (b.1.value, b.1.frame))
                    .then_with(|| a.0.file.cmp(&b.0.file))
            });
            for (i, (r, w)) in ranked.into_iter().take(per_metric).enumerate() {
                frames.push(WorstLink {
                    metric: *m,
                    rank: i + 1,
                    recording: r.recordings.join(";"),
                    file: r.file.display().to_string(),
                    recording_id: r.recording_id.clone(),
                    worst: w.clone(),
                    link: link(r, w.frame)?,
                });
            }
        }
        Ok(CatalogWorst {
            dataset: dataset.to_owned(),
            frames,
            without_properties: recordings
                .iter()
                .filter(|r| r.worst.is_empty())
                .map(|r| r.file.display().to_string())
                .collect(),
        })
    }

    fn table(&self, with_links: bool) -> TableModel {
        let mut header = vec!["metric", "rank", "recording", "frame", "time (s)", "value"];
        if with_links {
            header.push("link");
        }
        let mut t = TableModel::new(header);
        for f in &self.frames {
            let mut row = vec![
                f.metric.header().to_owned(),
                f.rank.to_string(),
                f.recording.clone(),
                f.worst.frame.to_string(),
                format!("{:.1}", f.worst.time_s),
                fmt(Some(f.worst.value)),
            ];
            if with_links {
                row.push(f.link.clone());
            }
            t.push(row);
        }
        t
    }
}

impl Export for CatalogWorst {
    fn json(&self) -> String {
        serde_json::to_string_pretty(self).expect("the worst frames serialise")
    }

    fn csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record([
            "metric",
            "rank",
            "recording",
            "file",
            "recording_id",
            "frame",
            "time_s",
            "value",
            "link",
        ])
        .expect("writing to memory");
        for f in &self.frames {
            w.write_record([
                f.metric.name().to_owned(),
                f.rank.to_string(),
                f.recording.clone(),
                f.file.clone(),
                f.recording_id.clone(),
                f.worst.frame.to_string(),
                format!("{}", f.worst.time_s),
                format!("{}", f.worst.value),
                f.link.clone(),
            ])
            .expect("writing to memory");
        }
        String::from_utf8(w.into_inner().expect("in memory")).expect("CSV of UTF-8 fields")
    }

    fn markdown(&self) -> String {
        let mut t = self.table(false);
        // the frame as a link a markdown viewer opens
        for (row, f) in t.rows.iter_mut().zip(&self.frames) {
            row[3] = format!("[{}]({})", f.worst.frame, f.link);
        }
        format!(
            "# Worst frames of the catalog {:?}\n\n{}\n",
            self.dataset,
            t.markdown()
        )
    }

    fn terminal(&self) -> String {
        let mut out = format!(
            "Worst frames of the catalog (each link opens the recording at the frame):\n{}\n",
            self.table(false).terminal()
        );
        for f in &self.frames {
            out.push_str(&format!(
                "{} #{} {} frame {}: {}\n",
                f.metric.header(),
                f.rank,
                f.recording,
                f.worst.frame,
                f.link
            ));
        }
        if !self.without_properties.is_empty() {
            out.push_str(&format!(
                "no worst frames named in: {} (replayed by an older esd-replay?)\n",
                self.without_properties.join(", ")
            ));
        }
        out
    }
}
