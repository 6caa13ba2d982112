//! A run's stored evaluations, read once and typed: each search's rows by step, with the dimensions the search
//! was stored with. The report, `dexco compare`, Python and the stage rules ([`super::results`]) read rows from
//! here, so that each reads the same rows the same way.

use crate::bayesopt::Dimension;
use crate::design::Param;
use crate::protocol::SearchId;
use crate::store::{Evaluation, Store, StoreError};
use std::collections::BTreeMap;

/// What each coordinate of a search's rows is.
#[derive(Debug, Clone, PartialEq)]
pub enum SearchDimensions {
    /// As stored with the search when its first row was written.
    Stored(Vec<Dimension>),
    /// Read back from the rows' designs and coordinates ([`super::searched_params`]): for a search stored
    /// before dexco stored its dimensions. `None` for a coordinate no parameter explains.
    ReadBack(Vec<Option<Param>>),
}

impl SearchDimensions {
    /// The parameter of each coordinate (`None` where a read-back one is not known).
    pub fn params(&self) -> Vec<Option<Param>> {
        match self {
            SearchDimensions::Stored(dims) => dims.iter().map(|d| Some(d.param)).collect(),
            SearchDimensions::ReadBack(params) => params.clone(),
        }
    }
}

/// One search as stored: its rows by step and its dimensions.
#[derive(Debug, Clone)]
struct Search {
    rows: Vec<Evaluation>,
    /// `None` for a search stored before its dimensions were (read back from its rows on request).
    dimensions: Option<Vec<Dimension>>,
}

/// Every stored evaluation of a run, per search ([`RunRows::read`]).
#[derive(Debug, Clone, Default)]
pub struct RunRows {
    searches: BTreeMap<SearchId, Search>,
}

impl RunRows {
    /// Reads every row of the store's study, and each search's stored dimensions: an error naming the key when
    /// a search's stored dimensions do not read.
    pub fn read(store: &Store) -> Result<RunRows, StoreError> {
        let mut searches: BTreeMap<SearchId, Search> = BTreeMap::new();
        for row in store.all()? {
            searches
                .entry(row.search)
                .or_insert_with(|| Search {
                    rows: Vec::new(),
                    dimensions: None,
                })
                .rows
                .push(row);
        }
        for (id, search) in &mut searches {
            // By step, as the store reads one search (`all` reads by id).
            search.rows.sort_by_key(|r| r.step);
            search.dimensions = store.meta_as(&id.dimensions_key())?;
        }
        Ok(RunRows { searches })
    }

    /// The rows of search `search`, by step (none when it has not run).
    pub fn search(&self, search: SearchId) -> &[Evaluation] {
        self.searches
            .get(&search)
            .map_or(&[][..], |s| s.rows.as_slice())
    }

    /// The row at (`search`, `step`), if stored.
    pub fn get(&self, search: SearchId, step: i64) -> Option<&Evaluation> {
        self.search(search).iter().find(|r| r.step == step)
    }

    /// Every row, by id (the order of the store's writes).
    pub fn all(&self) -> Vec<&Evaluation> {
        let mut all: Vec<&Evaluation> = self.searches.values().flat_map(|s| &s.rows).collect();
        all.sort_by_key(|r| r.id);
        all
    }

    /// The dimensions of search `search`: as stored with it, or, for a search stored before dexco stored them,
    /// read back from its rows.
    pub fn dimensions(&self, search: SearchId) -> SearchDimensions {
        match self.searches.get(&search) {
            Some(Search {
                dimensions: Some(d),
                ..
            }) => SearchDimensions::Stored(d.clone()),
            Some(Search { rows, .. }) => SearchDimensions::ReadBack(super::searched_params(rows)),
            None => SearchDimensions::Stored(Vec::new()),
        }
    }
}
