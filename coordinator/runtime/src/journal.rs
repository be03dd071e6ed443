//! The mission journal on disk: every phase transition, map, task, assignment and applied agent
//! event, in order, in an embedded database (redb). A batch of records is one write transaction,
//! synced to disk when it commits; the coordinator acknowledges events and sends routes only
//! after that. A restarted coordinator replays the journal to rebuild the mission.
//!
//! Opening follows one rule: nothing on disk is ever lost. A missing file starts a new mission; a
//! file holding an unfinished mission of the same fleet resumes it; a finished mission, another
//! fleet's or a file that cannot be read is refused, unless a new mission is asked for, and then
//! the old file is moved aside, not deleted.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use redb::{Database, Durability, ReadableDatabase, ReadableTable, TableDefinition};
use serde::{Deserialize, Serialize};
use vigna_domain::{AgentId, FleetId, Task, TaskId};
use vigna_wire::messages::{AgentEvent, MapResource, MissionStatus};

const RECORDS: TableDefinition<u64, &[u8]> = TableDefinition::new("records");
const META: TableDefinition<&str, &[u8]> = TableDefinition::new("meta");
/// The layout of a record; bumped when [`Record`] changes shape.
const FORMAT: u8 = 1;

/// One thing that happened to the mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// The mission after a phase transition.
    Mission(MissionStatus),
    /// A map published.
    Map(MapResource),
    /// The survey flight given to `agent`, with the plan's figures.
    Survey {
        task: TaskId,
        agent: AgentId,
        figures: BTreeMap<String, f64>,
    },
    TaskAdded {
        task: Task,
        label: String,
    },
    /// The in-field passes, in allocation order.
    FieldTasks(Vec<TaskId>),
    /// A route given to `agent` at `epoch`.
    Assigned {
        agent: AgentId,
        epoch: u64,
        tasks: Vec<TaskId>,
    },
    /// An agent event applied (exactly once, in the agent's order).
    Event(AgentEvent),
    /// A vehicle lost at `at_ms`, with the number of its tasks handed to others.
    Lost {
        agent: AgentId,
        at_ms: u64,
        reassigned: u32,
    },
    /// A coordinator (re)started on this journal at `at_ms`.
    Started {
        at_ms: u64,
    },
    /// A failed task reopened, to be given to another vehicle by the next assignment.
    Reopened {
        task: TaskId,
    },
}

#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error(
        "ledger {path}: cannot read it ({reason}); it is left as it is: pass --new-mission to move it aside and start a new mission"
    )]
    Unreadable { path: String, reason: String },
    #[error(
        "ledger {path}: it holds a finished mission; pass --new-mission to start another (the old ledger is moved aside, not deleted)"
    )]
    Finished { path: String },
    #[error(
        "ledger {path}: it holds the mission of fleet {found:?}, not {expected:?}; use another --ledger"
    )]
    OtherFleet {
        path: String,
        found: String,
        expected: String,
    },
    #[error("ledger {path}: {reason}")]
    Io { path: String, reason: String },
}

/// What [`open`] found.
pub enum Opened {
    /// A new mission, on an empty journal. `set_aside` names the old file moved out of the way.
    New {
        journal: Journal,
        set_aside: Option<PathBuf>,
    },
    /// An unfinished mission to carry on with, and its records.
    Resumed {
        journal: Journal,
        records: Vec<Record>,
    },
}

pub struct Journal {
    db: Database,
    path: PathBuf,
    next: u64,
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> JournalError {
    JournalError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

fn unreadable(path: &Path, e: impl std::fmt::Display) -> JournalError {
    JournalError::Unreadable {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// Opens the journal at `path` for `fleet` (see the module's rule). `now_ms` names a file moved
/// aside.
pub fn open(
    path: &Path,
    fleet: &FleetId,
    new_mission: bool,
    now_ms: u64,
) -> Result<Opened, JournalError> {
    if !path.exists() {
        return Ok(Opened::New {
            journal: Journal::create(path, fleet)?,
            set_aside: None,
        });
    }
    if new_mission {
        let aside = PathBuf::from(format!("{}.{now_ms}.old", path.display()));
        std::fs::rename(path, &aside).map_err(|e| io_err(path, e))?;
        return Ok(Opened::New {
            journal: Journal::create(path, fleet)?,
            set_aside: Some(aside),
        });
    }
    let db = Database::open(path).map_err(|e| unreadable(path, e))?;
    let (found, records) = read(&db, path)?;
    if found != fleet.as_str() {
        return Err(JournalError::OtherFleet {
            path: path.display().to_string(),
            found,
            expected: fleet.to_string(),
        });
    }
    let finished = records.iter().rev().find_map(|(_, r)| match r {
        Record::Mission(m) => Some(m.finished),
        _ => None,
    });
    if finished == Some(true) {
        return Err(JournalError::Finished {
            path: path.display().to_string(),
        });
    }
    let next = records.last().map_or(0, |(i, _)| i + 1);
    Ok(Opened::Resumed {
        journal: Journal {
            db,
            path: path.to_owned(),
            next,
        },
        records: records.into_iter().map(|(_, r)| r).collect(),
    })
}

/// Every record of the journal at `path`, with its index, and the fleet it belongs to (for
/// `vigna ledger show`; the file must not be open in a running coordinator).
pub fn read_file(path: &Path) -> Result<(String, Vec<(u64, Record)>), JournalError> {
    if !path.exists() {
        return Err(io_err(path, "no such file"));
    }
    let db = Database::open(path).map_err(|e| unreadable(path, e))?;
    read(&db, path)
}

fn read(db: &Database, path: &Path) -> Result<(String, Vec<(u64, Record)>), JournalError> {
    let txn = db.begin_read().map_err(|e| unreadable(path, e))?;
    let meta = txn.open_table(META).map_err(|e| unreadable(path, e))?;
    let format = meta
        .get("format")
        .map_err(|e| unreadable(path, e))?
        .map(|v| v.value().to_vec());
    if format.as_deref() != Some(&[FORMAT]) {
        return Err(unreadable(
            path,
            format!("not a vigna ledger of format {FORMAT} (format field {format:?})"),
        ));
    }
    let fleet = meta
        .get("fleet")
        .map_err(|e| unreadable(path, e))?
        .map(|v| String::from_utf8_lossy(v.value()).into_owned())
        .unwrap_or_default();
    let table = txn.open_table(RECORDS).map_err(|e| unreadable(path, e))?;
    let mut records = Vec::new();
    for item in table.iter().map_err(|e| unreadable(path, e))? {
        let (k, v) = item.map_err(|e| unreadable(path, e))?;
        let record = postcard::from_bytes::<Record>(v.value())
            .map_err(|e| unreadable(path, format!("record {}: {e}", k.value())))?;
        records.push((k.value(), record));
    }
    Ok((fleet, records))
}

impl Journal {
    fn create(path: &Path, fleet: &FleetId) -> Result<Self, JournalError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| io_err(path, e))?;
        }
        let db = Database::create(path).map_err(|e| io_err(path, e))?;
        let txn = db.begin_write().map_err(|e| io_err(path, e))?;
        {
            let mut meta = txn.open_table(META).map_err(|e| io_err(path, e))?;
            meta.insert("format", [FORMAT].as_slice())
                .map_err(|e| io_err(path, e))?;
            meta.insert("fleet", fleet.as_str().as_bytes())
                .map_err(|e| io_err(path, e))?;
            txn.open_table(RECORDS).map_err(|e| io_err(path, e))?;
        }
        txn.commit().map_err(|e| io_err(path, e))?;
        Ok(Self {
            db,
            path: path.to_owned(),
            next: 0,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes `records` in one transaction and syncs it to disk before returning.
    pub fn append(&mut self, records: &[Record]) -> Result<(), JournalError> {
        if records.is_empty() {
            return Ok(());
        }
        let path = &self.path;
        let mut txn = self.db.begin_write().map_err(|e| io_err(path, e))?;
        txn.set_durability(Durability::Immediate)
            .map_err(|e| io_err(path, e))?;
        {
            let mut table = txn.open_table(RECORDS).map_err(|e| io_err(path, e))?;
            for (i, r) in records.iter().enumerate() {
                let bytes = postcard::to_stdvec(r).map_err(|e| io_err(path, e))?;
                table
                    .insert(self.next + i as u64, bytes.as_slice())
                    .map_err(|e| io_err(path, e))?;
            }
        }
        txn.commit().map_err(|e| io_err(path, e))?;
        self.next += records.len() as u64;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fleet() -> FleetId {
        FleetId::new("test").unwrap()
    }

    fn mission(finished: bool) -> Record {
        let mut m = crate::mission_record::Mission::new(fleet(), "barolo")
            .status()
            .clone();
        m.finished = finished;
        Record::Mission(m)
    }

    #[test]
    fn records_survive_a_reopen_and_a_finished_mission_is_kept() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("state/ledger.redb");
        let Opened::New { mut journal, .. } = open(&path, &fleet(), false, 1).unwrap() else {
            panic!("a missing file starts a new mission");
        };
        let started = Record::Started { at_ms: 7 };
        journal.append(&[started.clone(), mission(false)]).unwrap();
        drop(journal);
        let Opened::Resumed {
            mut journal,
            records,
        } = open(&path, &fleet(), false, 2).unwrap()
        else {
            panic!("an unfinished mission resumes");
        };
        assert_eq!(records, vec![started.clone(), mission(false)]);
        journal.append(&[mission(true)]).unwrap();
        drop(journal);
        let err = open(&path, &fleet(), false, 3).err().unwrap();
        assert!(matches!(err, JournalError::Finished { .. }), "{err}");
        let other = open(&path, &FleetId::new("other").unwrap(), false, 3)
            .err()
            .unwrap();
        assert!(matches!(other, JournalError::OtherFleet { .. }), "{other}");
        // a new mission moves the old file aside, where it still reads back
        let Opened::New { set_aside, .. } = open(&path, &fleet(), true, 4).unwrap() else {
            panic!("--new-mission starts a new mission");
        };
        let aside = set_aside.unwrap();
        assert_eq!(read_file(&aside).unwrap().1.len(), 3);
        assert!(read_file(&path).unwrap().1.is_empty());
    }

    #[test]
    fn a_corrupt_file_is_refused_and_left_alone() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ledger.redb");
        std::fs::write(&path, b"not a database at all").unwrap();
        let err = open(&path, &fleet(), false, 1).err().unwrap();
        let text = err.to_string();
        assert!(matches!(err, JournalError::Unreadable { .. }), "{text}");
        assert!(text.contains("ledger.redb") && text.contains("--new-mission"));
        assert!(!text.contains('\n'));
        assert_eq!(std::fs::read(&path).unwrap(), b"not a database at all");
        let Opened::New { set_aside, .. } = open(&path, &fleet(), true, 9).unwrap() else {
            panic!("--new-mission sets a corrupt file aside");
        };
        assert_eq!(
            std::fs::read(set_aside.unwrap()).unwrap(),
            b"not a database at all"
        );
    }
}
