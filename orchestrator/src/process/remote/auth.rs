//! The shared secret between an orchestrator and a `formation host`, and the proof of it.
//!
//! The host hands out a fresh random nonce (32 bytes from the kernel) per `hello`; the
//! orchestrator's bridge answers with `HMAC-SHA256(secret, CONTEXT || nonce || job)`, where
//! `job` is the exact bytes of the run job it sends. The host recomputes it and compares in
//! constant time, and takes each nonce once: a recorded request cannot be replayed, a job cannot
//! be altered on the way, and the secret itself never crosses the network.

use hmac::{Hmac, KeyInit, Mac};
use sha2::Sha256;
use std::path::{Path, PathBuf};

/// Domain separation: a MAC made for anything else never verifies here.
const CONTEXT: &[u8] = b"formation-host-run-v1\0";

/// Fewest bytes a secret may have.
pub const MIN_SECRET: usize = 16;

/// Bytes of a nonce.
pub const NONCE_BYTES: usize = 32;

/// Why a secret cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SecretError {
    /// The file cannot be read. (The error is part of the message and not a `source`, so a
    /// chain printed with `{:#}` says it once.)
    #[error("cannot read the secret file {path}: {cause}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        cause: std::io::Error,
    },
    /// The path is not a regular file: a FIFO would block the read until someone writes to it,
    /// a folder or a device holds no secret.
    #[error("the secret file {path} is {kind}, not a regular file; write the secret into a file")]
    NotAFile {
        /// The file.
        path: PathBuf,
        /// What it is instead (`a FIFO`, `a folder`, ...).
        kind: &'static str,
    },
    /// The secret is too short to be worth anything.
    #[error(
        "the secret in {path} has {len} bytes, at least {MIN_SECRET} are needed (e.g. `head -c 32 /dev/urandom | base64 > {path}`)"
    )]
    Short {
        /// The file.
        path: PathBuf,
        /// Bytes it holds (trailing newlines left out).
        len: usize,
    },
}

/// A shared secret, read from a file (trailing newlines are not part of it).
#[derive(Clone)]
pub struct Secret(Vec<u8>);

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Secret(..)")
    }
}

impl Secret {
    /// Reads the secret of `path`.
    pub fn read(path: &Path) -> Result<Self, SecretError> {
        let read_err = |cause| SecretError::Read {
            path: path.to_path_buf(),
            cause,
        };
        let kind = std::fs::metadata(path).map_err(read_err)?.file_type();
        if !kind.is_file() {
            use std::os::unix::fs::FileTypeExt;
            let kind = if kind.is_fifo() {
                "a FIFO"
            } else if kind.is_dir() {
                "a folder"
            } else if kind.is_socket() {
                "a socket"
            } else {
                "a device"
            };
            return Err(SecretError::NotAFile {
                path: path.to_path_buf(),
                kind,
            });
        }
        let mut bytes = std::fs::read(path).map_err(read_err)?;
        while matches!(bytes.last(), Some(b'\n' | b'\r')) {
            bytes.pop();
        }
        if bytes.len() < MIN_SECRET {
            return Err(SecretError::Short {
                path: path.to_path_buf(),
                len: bytes.len(),
            });
        }
        Ok(Self(bytes))
    }

    /// A secret from bytes (tests, and the bridge, which gets it in its job).
    pub fn from_bytes(bytes: Vec<u8>) -> Self {
        Self(bytes)
    }

    /// The secret's bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.0
    }

    fn mac(&self) -> Hmac<Sha256> {
        let mut m = <Hmac<Sha256> as KeyInit>::new_from_slice(&self.0)
            .expect("HMAC takes keys of any length");
        m.update(CONTEXT);
        m
    }

    /// The proof for `job` under `nonce`, as lowercase hex.
    pub fn prove(&self, nonce: &[u8], job: &[u8]) -> String {
        let mut m = self.mac();
        m.update(nonce);
        m.update(job);
        hex(&m.finalize().into_bytes())
    }

    /// Whether `proof` (hex) is the proof for `job` under `nonce` (compared in constant time).
    pub fn verify(&self, nonce: &[u8], job: &[u8], proof: &str) -> bool {
        let Some(tag) = unhex(proof) else {
            return false;
        };
        let mut m = self.mac();
        m.update(nonce);
        m.update(job);
        m.verify_slice(&tag).is_ok()
    }
}

/// A fresh random nonce from the kernel.
pub fn nonce() -> std::io::Result<[u8; NONCE_BYTES]> {
    use std::io::Read;
    let mut n = [0u8; NONCE_BYTES];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut n)?;
    Ok(n)
}

/// Lowercase hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// The bytes of hex text, if it is hex.
pub fn unhex(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) || !s.is_ascii() {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).ok())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{Secret, hex, nonce, unhex};

    #[test]
    fn a_proof_verifies_only_for_its_secret_nonce_and_job() {
        let s = Secret::from_bytes(b"0123456789abcdef-shared".to_vec());
        let n = nonce().unwrap();
        let p = s.prove(&n, b"{job}");
        assert!(s.verify(&n, b"{job}", &p));
        assert!(!s.verify(&n, b"{jab}", &p));
        assert!(!s.verify(&nonce().unwrap(), b"{job}", &p));
        let other = Secret::from_bytes(b"0123456789abcdef-other".to_vec());
        assert!(!other.verify(&n, b"{job}", &p));
        assert!(!s.verify(&n, b"{job}", "zz"));
        assert!(!s.verify(&n, b"{job}", ""));
    }

    #[test]
    fn hex_round_trips() {
        assert_eq!(hex(&[0, 15, 255]), "000fff");
        assert_eq!(unhex("000fff"), Some(vec![0, 15, 255]));
        assert_eq!(unhex("0g"), None);
        assert_eq!(unhex("abc"), None);
    }

    #[test]
    fn short_secrets_and_missing_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s");
        std::fs::write(&p, "short\n").unwrap();
        assert!(
            Secret::read(&p)
                .unwrap_err()
                .to_string()
                .contains("at least 16")
        );
        std::fs::write(&p, "a-long-enough-secret\n").unwrap();
        assert_eq!(Secret::read(&p).unwrap().bytes(), b"a-long-enough-secret");
        assert!(Secret::read(&dir.path().join("none")).is_err());
        // A folder or a FIFO is named as such at once (a FIFO would block the read), and the
        // OS error of a missing file is said once in the whole chain.
        let e = Secret::read(dir.path()).err().unwrap();
        assert!(
            e.to_string().contains("is a folder, not a regular file"),
            "{e}"
        );
        let fifo = dir.path().join("fifo");
        assert!(
            std::process::Command::new("mkfifo")
                .arg(&fifo)
                .status()
                .unwrap()
                .success()
        );
        let e = Secret::read(&fifo).err().unwrap();
        assert!(
            e.to_string().contains("is a FIFO, not a regular file"),
            "{e}"
        );
        let e = anyhow::Error::from(Secret::read(&dir.path().join("none")).err().unwrap());
        assert_eq!(format!("{e:#}").matches("os error 2").count(), 1, "{e:#}");
    }
}
