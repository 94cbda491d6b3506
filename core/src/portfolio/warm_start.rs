//! The warm-start policy: which members of which portfolio a tuning run evaluates first, and
//! what the user is told about it. The host only says where the portfolio comes from.

use super::Portfolio;
use crate::space::{ConfigSpace, Configuration};
use crate::tune::model_tuner::fit_portfolio;
use crate::{Error, Result};
use serde_json::Value;
use std::path::PathBuf;

const CONTEXT: &str = "warm start";

/// Where a run's portfolio comes from.
#[derive(Clone, Debug)]
pub enum PortfolioSource {
    /// No warm start.
    None,
    /// The portfolio this build ships (`None` when it ships none yet).
    Default(Option<Box<Portfolio>>),
    File(PathBuf),
}

impl PortfolioSource {
    /// `none`, `default` or a path, as a user writes it; `default` is the shipped one, which
    /// `shipped` reads only then.
    pub fn named(
        which: &str,
        shipped: impl FnOnce() -> Result<Option<Portfolio>>,
    ) -> Result<PortfolioSource> {
        Ok(match which {
            "none" => PortfolioSource::None,
            "default" => PortfolioSource::Default(shipped()?.map(Box::new)),
            file => PortfolioSource::File(PathBuf::from(file)),
        })
    }
}

/// What a warm start takes from a portfolio: its members (name, configuration) and a label
/// for the run.
#[derive(Clone, Debug, PartialEq)]
pub struct PortfolioStart {
    pub members: Vec<(String, Value)>,
    pub label: String,
}

/// The first `size` members of the portfolio, with notes for the user (a missing default, a
/// short portfolio, data the portfolio was built on), to print once the run has passed its
/// checks. Errors name the field `portfolio_size`.
pub fn portfolio_members(
    source: PortfolioSource,
    size: usize,
    data_hash: &str,
) -> Result<(Option<PortfolioStart>, Vec<String>)> {
    if size == 0 {
        return Err(Error::invalid(
            CONTEXT,
            "portfolio_size",
            "must be at least 1 (use no portfolio for no warm start)",
        ));
    }
    let mut notes = Vec::new();
    let (p, source) = match source {
        PortfolioSource::None => return Ok((None, notes)),
        PortfolioSource::Default(Some(p)) => (*p, "default".to_string()),
        PortfolioSource::Default(None) => {
            notes.push(
                "note: this build ships no default portfolio yet (portfolios/default/portfolio.json \
                 is built by `mpcfolio meta run portfolios/default-meta`); starting from the \
                 initial design"
                    .to_string(),
            );
            return Ok((None, notes));
        }
        PortfolioSource::File(path) => (Portfolio::read(&path)?, path.display().to_string()),
    };
    if let Some(d) = leaked_dataset(&p, data_hash) {
        notes.push(format!(
            "note: these data are `{d}`, one of the datasets the portfolio {source} was built \
             on: a result on them is not a fair test of the warm start"
        ));
    }
    let total = p.members.len();
    if size > total {
        notes.push(format!(
            "note: a portfolio size of {size} is larger than the portfolio {source} ({total} \
             members): using all {total}"
        ));
    }
    let mut members = Vec::new();
    for (i, m) in p.members.iter().take(size).enumerate() {
        let config = m.config.clone().ok_or_else(|| {
            Error::invalid(
                &source,
                format!("member {i} (`{}`)", m.name),
                "has no configuration",
            )
        })?;
        members.push((m.name.clone(), config));
    }
    let label = format!("{source} (first {} of {total} members)", members.len());
    Ok((Some(PortfolioStart { members, label }), notes))
}

/// The configurations a run starts with, the label of their portfolio and how many members it
/// offered (more than the configurations when some were of classes the run did not choose).
pub type FittedStart = (Vec<Configuration>, String, usize);

/// The members a model-tuning run evaluates first: [`portfolio_members`] that fit `space`;
/// a member that does not is skipped with a warning note, or refused with `strict`. The notes
/// come back also when there is no warm start.
pub fn warm_start(
    source: PortfolioSource,
    size: usize,
    strict: bool,
    space: &ConfigSpace,
    data_hash: &str,
) -> Result<(Option<FittedStart>, Vec<String>)> {
    // The shipped portfolio covers every class; a run that chose fewer classes simply uses the
    // members of its own, and a run with none of them starts from the initial design.
    let shipped = matches!(source, PortfolioSource::Default(_));
    let (start, mut notes) = portfolio_members(source, size, data_hash)?;
    let Some(PortfolioStart { members, label }) = start else {
        return Ok((None, notes));
    };
    let configs: Vec<Value> = members.iter().map(|(_, c)| c.clone()).collect();
    let (fit, skipped) = fit_portfolio(space, &configs);
    if shipped {
        if !skipped.is_empty() {
            let (k, n) = (skipped.len(), members.len());
            notes.push(if fit.is_empty() {
                format!(
                    "note: portfolio {label}: none of its members is of the chosen model                      classes; starting from the initial design"
                )
            } else {
                format!(
                    "note: portfolio {label}: {k} of its {n} members are of other model classes                      than the chosen ones and are left out"
                )
            });
        }
        if fit.is_empty() {
            return Ok((None, notes));
        }
        let offered = members.len();
        return Ok((Some((fit, label, offered)), notes));
    }
    for (i, why) in &skipped {
        let name = &members[*i].0;
        if strict {
            return Err(Error::invalid(
                &label,
                format!("member {i} (`{name}`)"),
                why.clone(),
            ));
        }
        notes.push(format!(
            "warning: portfolio {label}: member {i} (`{name}`) does not fit the space and is \
             skipped: {why}"
        ));
    }
    if fit.is_empty() {
        return Err(Error::invalid(
            &label,
            "members",
            "none of the members fits the space of the chosen model classes",
        ));
    }
    let offered = members.len();
    Ok((Some((fit, label, offered)), notes))
}

/// The name of the dataset the portfolio was built on whose hash is `data_hash`, if any.
fn leaked_dataset(p: &Portfolio, data_hash: &str) -> Option<String> {
    let datasets = p.provenance.meta.as_ref()?["plan"]["datasets"].as_array()?;
    datasets
        .iter()
        .find(|d| d["hash"].as_str() == Some(data_hash))
        .and_then(|d| d["name"].as_str().map(str::to_string))
}
