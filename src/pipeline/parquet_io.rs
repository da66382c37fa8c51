//! Reproducible Parquet bytes.
//!
//! Every writer property that could vary between runs, machines or parquet
//! versions' defaults is pinned here, so the same table always gives the same
//! bytes and hence the same content hash:
//! `created_by`, writer version, compression, dictionary encoding, row-group
//! and page limits, statistics level, bloom filters (off) and the key-value
//! metadata (the slot name and schema version only).

use super::error::StoreError;
use arrow_array::RecordBatch;
use arrow_schema::SchemaRef;
use bytes::Bytes;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties, WriterVersion};

/// The `created_by` string of every artifact. Deliberately free of the parquet
/// crate's version so a dependency bump alone does not change artifact bytes.
pub const CREATED_BY: &str = "pbfsim";
/// Rows per row group of a table (but those of [`SLOT_ROW_GROUP_ROWS`]).
pub const ROW_GROUP_ROWS: usize = 1 << 16;

/// Tables with row groups of their own size (slot name, rows per row group).
///
/// `thermal_frames` (every particle at every output time) is streamed by the
/// `heat` stage ([`StreamEncoder`]), whose writer holds one row group until
/// it is full: at 65536 rows its column writers held 6.2 MB at their peak
/// (`heaptrack` of `pbfsim bench --case` memory_heat: page buffers that grow
/// by doubling, and the compressed pages), 2.4 times the row group's 2.6 MB
/// of values and 3.1 kB per particle of a 2000-particle bed. 8192 rows hold
/// an eighth of that, fixed whatever the bed size and the frame count, while
/// the values still outweigh each row group's metadata (six column chunks
/// of statistics and offsets, about 1 kB, against 320 kB).
pub const SLOT_ROW_GROUP_ROWS: &[(&str, usize)] = &[("thermal_frames", 1 << 13)];

/// Rows per row group of the table of `slot`.
pub fn row_group_rows(slot: &str) -> usize {
    SLOT_ROW_GROUP_ROWS.iter().find(|(s, _)| *s == slot).map_or(ROW_GROUP_ROWS, |&(_, rows)| rows)
}

/// The pinned writer properties, with `slot` recorded in the file metadata
/// and its row-group size ([`row_group_rows`]).
pub fn writer_properties(slot: &str) -> WriterProperties {
    let rows = row_group_rows(slot);
    WriterProperties::builder()
        .set_created_by(CREATED_BY.to_string())
        .set_writer_version(WriterVersion::PARQUET_1_0)
        .set_compression(Compression::SNAPPY)
        .set_dictionary_enabled(false)
        .set_statistics_enabled(EnabledStatistics::Chunk)
        .set_max_row_group_row_count(Some(rows))
        .set_data_page_row_count_limit(rows)
        .set_data_page_size_limit(1 << 20)
        .set_write_batch_size(1024)
        .set_bloom_filter_enabled(false)
        .set_key_value_metadata(Some(vec![KeyValue::new("pbfsim.slot".to_string(), slot.to_string())]))
        .build()
}

/// Encodes `batch` as Parquet bytes with the pinned properties.
pub fn encode(slot: &str, batch: &RecordBatch) -> Result<Vec<u8>, StoreError> {
    let mut buf = Vec::new();
    let mut w = ArrowWriter::try_new(&mut buf, batch.schema(), Some(writer_properties(slot)))?;
    w.write(batch)?;
    w.close()?;
    Ok(buf)
}

/// A Parquet encoder fed batch by batch, with the pinned properties, into
/// any writer (a file of the store, [`super::store::ObjectWriter`], or memory),
/// so a stage can emit a table larger than it wants to hold. It buffers at
/// most one row group ([`row_group_rows`] of the slot, encoded) before writing it.
///
/// The bytes are those of [`encode`] on the concatenation of the batches,
/// however the rows were split into batches: row groups are cut every
/// [`row_group_rows`] rows, a row group is one page per column (the row
/// limit of a page equals the row-group size and the page size limit is
/// never reached by a 64-bit column of that many rows), values are PLAIN
/// without definition levels (non-nullable) and the statistics are per
/// column chunk (unit test `streamed_batches_give_the_bytes_of_one_batch`).
pub struct StreamEncoder<W: std::io::Write + Send> {
    writer: ArrowWriter<W>,
    schema: SchemaRef,
    rows: usize,
}

impl<W: std::io::Write + Send> StreamEncoder<W> {
    /// An encoder of a table with `schema`, recording `slot` in the file metadata.
    pub fn new(slot: &str, schema: SchemaRef, sink: W) -> Result<Self, StoreError> {
        Ok(Self { writer: ArrowWriter::try_new(sink, schema.clone(), Some(writer_properties(slot)))?, schema, rows: 0 })
    }

    /// Appends the rows of `batch`, whose fields must be the table's.
    pub fn write(&mut self, batch: &RecordBatch) -> Result<(), StoreError> {
        if batch.schema().fields() != self.schema.fields() {
            return Err(StoreError::Schema { slot: String::new(), message: format!("got {:?}, want {:?}", batch.schema().fields(), self.schema.fields()) });
        }
        self.writer.write(batch)?;
        self.rows += batch.num_rows();
        Ok(())
    }

    /// Rows written so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Writes the last row group and the footer; returns the sink.
    pub fn finish(self) -> Result<W, StoreError> {
        Ok(self.writer.into_inner()?)
    }
}

/// Decodes Parquet bytes into one batch (row groups concatenated in order).
///
/// Malformed bytes give an error, never a panic: the parquet crate panics on
/// some corrupt files (found by `tests/fuzz.rs`, e.g. "column start and
/// length should not be negative"), so such a panic is caught and reported
/// as [`StoreError::Malformed`]. The store re-hashes every artifact before
/// decoding it, so only bytes pbfsim wrote normally get here.
pub fn decode(bytes: Bytes) -> Result<RecordBatch, StoreError> {
    match std::panic::catch_unwind(|| decode_unchecked(bytes)) {
        Ok(r) => r,
        Err(p) => {
            let message = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "the Parquet reader failed".to_string());
            Err(StoreError::Malformed(message))
        }
    }
}

fn decode_unchecked(bytes: Bytes) -> Result<RecordBatch, StoreError> {
    let builder = ParquetRecordBatchReaderBuilder::try_new(bytes)?;
    // The file-level key-value metadata (slot name) is not part of the table.
    let schema: SchemaRef = std::sync::Arc::new(arrow_schema::Schema::new(builder.schema().fields().clone()));
    let reader = builder.with_batch_size(ROW_GROUP_ROWS).build()?;
    let batches = reader
        .map(|b| b.and_then(|b| b.with_schema(schema.clone())))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(arrow_select::concat::concat_batches(&schema, &batches)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::{Float64Array, UInt32Array};
    use arrow_schema::{DataType, Field, Schema};
    use std::sync::Arc;

    fn table(n: u32) -> RecordBatch {
        let schema = Arc::new(Schema::new(vec![
            Field::new("particle_id", DataType::UInt32, false),
            Field::new("radius_m", DataType::Float64, false),
        ]));
        let ids = UInt32Array::from_iter_values(0..n);
        let r = Float64Array::from_iter_values((0..n).map(|i| 1e-5 + i as f64 * 1e-9));
        RecordBatch::try_new(schema, vec![Arc::new(ids), Arc::new(r)]).unwrap()
    }

    #[test]
    fn same_table_same_bytes() {
        let a = encode("particles", &table(1000)).unwrap();
        let b = encode("particles", &table(1000)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, encode("particles", &table(999)).unwrap());
    }

    #[test]
    fn round_trip_across_row_groups() {
        let t = table(ROW_GROUP_ROWS as u32 * 2 + 17);
        let back = decode(Bytes::from(encode("particles", &t).unwrap())).unwrap();
        assert_eq!(back, t);
    }

    /// Consistency check of [`StreamEncoder`] against [`encode`]: the same
    /// rows, split into batches of odd sizes across row-group boundaries,
    /// give the same bytes.
    #[test]
    fn streamed_batches_give_the_bytes_of_one_batch() {
        let n = ROW_GROUP_ROWS * 2 + 4321;
        let t = table(n as u32);
        let whole = encode("frames", &t).unwrap();
        for step in [1000, 2000, 4097, ROW_GROUP_ROWS, n] {
            let mut e = StreamEncoder::new("frames", t.schema(), Vec::new()).unwrap();
            let mut at = 0;
            while at < n {
                let len = step.min(n - at);
                e.write(&t.slice(at, len)).unwrap();
                at += len;
            }
            assert_eq!(e.rows(), n);
            assert!(e.finish().unwrap() == whole, "batches of {step} rows");
        }
        // A slot with row groups of its own size: streamed batches give the
        // bytes of one batch too, and its row groups are that size.
        let rows = row_group_rows("thermal_frames");
        assert!(rows < ROW_GROUP_ROWS);
        let whole = encode("thermal_frames", &t).unwrap();
        assert_ne!(whole, encode("frames", &t).unwrap());
        for step in [1000, rows, rows + 1, 2000 * 5] {
            let mut e = StreamEncoder::new("thermal_frames", t.schema(), Vec::new()).unwrap();
            let mut at = 0;
            while at < n {
                let len = step.min(n - at);
                e.write(&t.slice(at, len)).unwrap();
                at += len;
            }
            assert!(e.finish().unwrap() == whole, "thermal_frames in batches of {step} rows");
        }
        let b = ParquetRecordBatchReaderBuilder::try_new(Bytes::from(whole.clone())).unwrap();
        assert_eq!(b.metadata().num_row_groups(), n.div_ceil(rows));
        assert_eq!(b.metadata().row_group(0).num_rows(), rows as i64);
        assert_eq!(decode(Bytes::from(whole)).unwrap(), t);
        // An empty table too.
        let empty = table(0);
        let e = StreamEncoder::new("frames", empty.schema(), Vec::new()).unwrap();
        assert!(e.finish().unwrap() == encode("frames", &empty).unwrap());
    }

    #[test]
    fn pinned_created_by() {
        let bytes = Bytes::from(encode("x", &table(3)).unwrap());
        let b = ParquetRecordBatchReaderBuilder::try_new(bytes).unwrap();
        assert_eq!(b.metadata().file_metadata().created_by(), Some(CREATED_BY));
    }
}
