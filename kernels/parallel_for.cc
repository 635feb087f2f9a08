#include <algorithm>
#include <cmath>
#include <limits>

#include "marangoni/kernels/parallel_for.h"

namespace marangoni::kernels {

ThreadChooser::ThreadChooser(const ThreadChooserOptions& options) : options_(options) {
  const int most = std::max(1, options_.max_threads);
  for (int k = 1; k < most; k *= 2) counts_.push_back(k);
  counts_.push_back(most);
  estimates_.resize(counts_.size());
}

bool ThreadChooser::eligible(std::size_t index, double work) const {
  return index == 0 || work >= double(counts_[index]) * options_.min_work_per_thread;
}

std::size_t ThreadChooser::best_index(double work) const {
  std::size_t b = 0;
  for (std::size_t i = 1; i < counts_.size(); ++i) {
    if (!eligible(i, work) || estimates_[i].rate < 0.0) continue;
    const double rb = estimates_[b].rate;
    if (rb < 0.0 || estimates_[i].rate < (1.0 - options_.margin) * rb) b = i;
  }
  return b;
}

int ThreadChooser::best() const { return counts_[best_index(std::numeric_limits<double>::infinity())]; }

double ThreadChooser::seconds_per_work(int threads) const {
  for (std::size_t i = 0; i < counts_.size(); ++i)
    if (counts_[i] == threads) return estimates_[i].rate;
  return -1.0;
}

int ThreadChooser::threads_for(double work) {
  for (std::size_t i = 0; i < counts_.size(); ++i) {
    if (eligible(i, work) && estimates_[i].rate < 0.0) {
      last_exploration_ = batches_;
      credit_ = 0.0;
      return counts_[i];
    }
  }
  const std::size_t b = best_index(work);
  if (batches_ - last_exploration_ < options_.min_explore_interval) return counts_[b];
  // The least recently run other count (the fewest threads among equals).
  std::size_t k = b;
  for (std::size_t i = 0; i < counts_.size(); ++i) {
    if (i == b || !eligible(i, work)) continue;
    if (k == b || estimates_[i].last_batch < estimates_[k].last_batch) k = i;
  }
  if (k == b) return counts_[b];
  const double extra = std::max(0.0, estimates_[k].rate - estimates_[b].rate) * work;
  if (credit_ < extra) return counts_[b];
  last_exploration_ = batches_;
  credit_ = 0.0;
  return counts_[k];
}

void ThreadChooser::record(int threads, double work, double seconds) {
  if (!(work > 0.0) || !(seconds >= 0.0) || !std::isfinite(seconds / work)) return;
  const auto it = std::find(counts_.begin(), counts_.end(), threads);
  if (it == counts_.end()) return;
  Estimate& e = estimates_[std::size_t(it - counts_.begin())];
  const double rate = seconds / work;
  e.rate = e.rate < 0.0 ? rate : e.rate + options_.smoothing * (rate - e.rate);
  e.last_batch = batches_++;
  credit_ += options_.explore_fraction * seconds;
}

}  // namespace marangoni::kernels
