//! The driver's side of lingering tasks: units handed to a task that ran out of its own
//! through its inbox (`task::Inbox` is the task's side), within its time left.

use super::files::unix_now;
use super::{task, SlurmExecutor, Submission, Task, Unit, LINGER_MARGIN_S};
use crate::Result;
use std::path::Path;
use std::time::Instant;

impl SlurmExecutor {
    pub(super) fn lingers(&self) -> bool {
        !self.settings.linger.is_zero()
    }

    /// Hands queued units to the tasks waiting in their inboxes, shared as `flush` shares them
    /// among new tasks, each only as many as its time limit still allows.
    pub(super) fn send_to_idle(&mut self) -> Result<()> {
        if self.queued.is_empty() || !self.tasks.values().any(Task::idle) {
            return Ok(());
        }
        if self
            .tasks
            .values()
            .any(|t| t.idle() && t.time_left.is_none())
        {
            // It ran and finished before `squeue` saw it run: ask now, not a round trip later.
            self.last_squeue = Some(Instant::now());
            self.check_tasks()?;
        }
        let mut idle: Vec<String> = self
            .tasks
            .iter()
            .filter(|(_, t)| t.idle())
            .map(|(id, _)| id.clone())
            .collect();
        idle.sort();
        let per_task = self.per_task();
        let timeout = self.settings.timeout.as_secs_f64();
        for id in idle {
            if self.queued.is_empty() {
                break;
            }
            let Some(task) = self.tasks.get(&id) else {
                continue;
            };
            let left = task
                .time_left
                .map_or(0.0, |(left, seen)| left - seen.elapsed().as_secs_f64());
            let room = (left - self.settings.linger.as_secs_f64() - LINGER_MARGIN_S) / timeout;
            let n = per_task
                .min(self.queued.len())
                .min(room.max(0.0).floor() as usize);
            if n == 0 {
                // Too close to its time limit, or its time is unknown: let it go.
                self.close_idle(&id);
                continue;
            }
            let units: Vec<Unit> = self.queued.drain(..n).collect();
            let seq = self.seq;
            let dir = task::inbox_dir(&self.slurm_dir, &id);
            let list = dir.join(format!("{seq}.list"));
            let text: String = units
                .iter()
                .map(|u| format!("{}\n", self.files.job_path(&u.key).display()))
                .collect();
            if !drop_into_inbox(&dir, &list, &text) {
                // It closed its inbox meanwhile: it is ending, and the units go elsewhere.
                for u in units.into_iter().rev() {
                    self.queued.push_front(u);
                }
                self.tasks.remove(&id);
                continue;
            }
            self.seq += 1;
            let submitted = unix_now();
            let (array_job, index) = (task.array_job, task.index);
            let mut tasks = vec![Vec::new(); index];
            tasks.push(units.iter().map(|u| u.key.clone()).collect());
            self.ledger.append(&Submission {
                seq,
                array_job,
                list,
                tasks,
                submitted_unix: submitted,
                inbox: true,
                linger: true,
            })?;
            let task = self.tasks.get_mut(&id).expect("looked up above");
            for (k, mut u) in units.into_iter().enumerate() {
                u.submitted_unix = submitted;
                u.via_inbox = true;
                u.first_in_list = k == 0;
                task.keys.push(u.key.clone());
                self.in_flight.insert(u.key.clone(), (u, id.clone()));
            }
        }
        Ok(())
    }

    /// Tells an idle task to end (it may already have), and frees its slot.
    pub(super) fn close_idle(&mut self, id: &str) {
        let dir = task::inbox_dir(&self.slurm_dir, id);
        let _ = std::fs::rename(&dir, task::closed_inbox(&dir));
        self.tasks.remove(id);
    }
}

/// Writes a list into an inbox by rename, so the task reads it whole; `false` when the inbox
/// is closed (the task renamed it away, so neither the file nor the rename can land there).
fn drop_into_inbox(dir: &Path, list: &Path, text: &str) -> bool {
    let part = dir.join(".part");
    std::fs::write(&part, text).is_ok() && std::fs::rename(&part, list).is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_closed_inbox_refuses_lists_and_keeps_what_reached_it() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = task::inbox_dir(tmp.path(), "7_0");
        std::fs::create_dir_all(&dir).unwrap();
        assert!(drop_into_inbox(&dir, &dir.join("3.list"), "a.job.json\n"));
        // The task gives up and closes: the list sent before is in the closed inbox, and a
        // later one cannot land anywhere the task would miss it.
        let closed = task::closed_inbox(&dir);
        std::fs::rename(&dir, &closed).unwrap();
        assert_eq!(
            std::fs::read_to_string(closed.join("3.list")).unwrap(),
            "a.job.json\n"
        );
        assert!(!drop_into_inbox(&dir, &dir.join("4.list"), "b.job.json\n"));
        assert!(!dir.exists() && !closed.join("4.list").exists());
    }
}
