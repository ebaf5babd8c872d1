//! The compact binary form of environment snapshots (what pickling and copies with Python drivers use): a
//! fixed header (magic, kind, layout version), the snapshot in postcard's serde encoding, and a CRC-32 of
//! both, so that a corrupted snapshot is refused rather than restored as another valid state (most
//! changed bytes of a postcard encoding still decode). The JSON form stays the readable one; both hold
//! the same fields, and a JSON snapshot that does not read gets the header's diagnoses too
//! ([`misread_json`]).
//!
//! A snapshot's config is the one part whose deserialisation needs a self-describing format (an MPC config
//! may be a preset name or its fields), so in the binary form it travels as its JSON text
//! ([`config_as_text_in_binary`]); everything else, floats included, is encoded bit for bit.

use serde::de::DeserializeOwned;
use serde::Serialize;

use super::environment::SNAPSHOT_VERSION;
use crate::error::EnvError;

/// The first bytes of every binary snapshot.
const MAGIC: &[u8; 6] = b"LCMPC\0";

/// What a snapshot holds, so that one kind's bytes (or JSON) are not read as the other's.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SnapshotKind {
    AgentEnv = 1,
    Batch = 2,
}

impl SnapshotKind {
    /// Whose snapshot the kind with header byte `code` is, as errors say it.
    fn whose(code: u8) -> &'static str {
        match code {
            1 => "a single environment's",
            2 => "a batch's",
            _ => "an unknown kind of",
        }
    }
}

fn wrong_kind(found: u8, needed: SnapshotKind) -> EnvError {
    EnvError::config(
        "state",
        format!("this is {} snapshot, {} is needed", SnapshotKind::whose(found), SnapshotKind::whose(needed as u8)),
    )
}

/// A snapshot of another layout version than this build's.
pub(crate) fn other_version(found: impl std::fmt::Display) -> EnvError {
    EnvError::config("state.version", format!("this build reads snapshots of version {SNAPSHOT_VERSION}, got {found}"))
}

/// For JSON text that did not read as a snapshot of `kind`, the reason a field's error would hide, if it
/// is one the binary form's header states: the other kind's snapshot (a batch's holds `slots`, a single
/// environment's `sim`) or another layout version (whose fields differ).
pub fn misread_json(kind: SnapshotKind, text: &str) -> Option<EnvError> {
    let value: serde_json::Value = serde_json::from_str(text).ok()?;
    let fields = value.as_object()?;
    let found = match (fields.contains_key("slots"), fields.contains_key("sim")) {
        (true, false) => SnapshotKind::Batch,
        (false, true) => SnapshotKind::AgentEnv,
        _ => return None,
    };
    if found != kind {
        return Some(wrong_kind(found as u8, kind));
    }
    let version = match found {
        SnapshotKind::AgentEnv => fields.get("version"),
        SnapshotKind::Batch => value.pointer("/slots/0/env/version"),
    }?;
    (version.as_u64() != Some(u64::from(SNAPSHOT_VERSION))).then(|| other_version(version))
}

/// Header length: magic, kind byte, little-endian `u32` version.
const HEADER_LEN: usize = MAGIC.len() + 1 + 4;

/// Length of the trailing checksum: the little-endian CRC-32 of everything before it.
const CHECKSUM_LEN: usize = 4;

/// `value` after the header of `kind`, then the checksum.
pub(crate) fn encode<T: Serialize>(kind: SnapshotKind, value: &T) -> Result<Vec<u8>, EnvError> {
    let mut bytes = Vec::with_capacity(4096);
    bytes.extend_from_slice(MAGIC);
    bytes.push(kind as u8);
    bytes.extend_from_slice(&SNAPSHOT_VERSION.to_le_bytes());
    postcard::to_io(value, &mut bytes).map_err(|e| EnvError::config("state", format!("cannot encode: {e}")))?;
    let checksum = crc32fast::hash(&bytes);
    bytes.extend_from_slice(&checksum.to_le_bytes());
    Ok(bytes)
}

/// The snapshot of `kind` in `bytes`; a foreign, truncated, tampered or other-version input is an error
/// that says which. The checksum is checked before the header's kind and version, which it covers, so
/// that a changed header byte reads as corruption rather than as another kind or version. Layouts before
/// 6 carry no checksum: bytes whose checksum fails and whose header names another version are either.
pub(crate) fn decode<T: DeserializeOwned>(kind: SnapshotKind, bytes: &[u8]) -> Result<T, EnvError> {
    let invalid = |reason: String| EnvError::config("state", reason);
    if bytes.len() < HEADER_LEN + CHECKSUM_LEN || &bytes[..MAGIC.len()] != MAGIC {
        return Err(invalid("not a LaneChangeMPC environment snapshot (its header is missing)".into()));
    }
    let version_bytes: [u8; 4] = bytes[MAGIC.len() + 1..HEADER_LEN].try_into().expect("four header bytes");
    let version = u32::from_le_bytes(version_bytes);
    let (content, checksum) = bytes.split_at(bytes.len() - CHECKSUM_LEN);
    let checksum = u32::from_le_bytes(checksum.try_into().expect("four checksum bytes"));
    if crc32fast::hash(content) != checksum {
        return Err(if version == SNAPSHOT_VERSION {
            invalid("corrupt or truncated snapshot: its checksum does not match its bytes".into())
        } else {
            EnvError::config(
                "state.version",
                format!(
                    "a corrupt snapshot (its checksum does not match its bytes), or one of layout version {version}: this build reads version {SNAPSHOT_VERSION}"
                ),
            )
        });
    }
    let found_kind = bytes[MAGIC.len()];
    if found_kind != kind as u8 {
        return Err(wrong_kind(found_kind, kind));
    }
    if version != SNAPSHOT_VERSION {
        return Err(other_version(version));
    }
    let (value, rest) = postcard::take_from_bytes(&content[HEADER_LEN..])
        .map_err(|e| invalid(format!("truncated or corrupt snapshot: {e}")))?;
    if !rest.is_empty() {
        return Err(invalid(format!("corrupt snapshot: {} bytes after its end", rest.len())));
    }
    Ok(value)
}

/// Serde adapter for a snapshot's config: the usual form in human-readable formats (JSON), its JSON text
/// in binary ones.
pub(crate) mod config_as_text_in_binary {
    use serde::de::{DeserializeOwned, Error as _};
    use serde::ser::Error as _;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<T: Serialize, S: Serializer>(value: &T, serializer: S) -> Result<S::Ok, S::Error> {
        if serializer.is_human_readable() {
            value.serialize(serializer)
        } else {
            serde_json::to_string(value).map_err(S::Error::custom)?.serialize(serializer)
        }
    }

    pub fn deserialize<'de, T: DeserializeOwned, D: Deserializer<'de>>(deserializer: D) -> Result<T, D::Error> {
        if deserializer.is_human_readable() {
            T::deserialize(deserializer)
        } else {
            let text = String::deserialize(deserializer)?;
            serde_json::from_str(&text).map_err(|e| D::Error::custom(format!("config: {e}")))
        }
    }
}
