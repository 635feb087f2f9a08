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

int ThreadChooser::best() const {
  return counts_[best_index(std::numeric_limits<double>::infinity())];
}

double ThreadChooser::seconds_per_work(int threads) const {
  for (std::size_t i = 0; i < counts_.size(); ++i)
    if (counts_[i] == threads) return estimates_[i].rate;
  return -1.0;
}

int ThreadChooser::explore(std::size_t k, std::size_t b, double work) {
  last_exploration_ = batches_;
  exploring_ = k;
  best_seconds_ = estimates_[b].rate < 0.0 ? -1.0 : estimates_[b].rate * work;
  return counts_[k];
}

int ThreadChooser::threads_for(double work) {
  exploring_ = kNone;
  const std::size_t b = best_index(work);
  for (std::size_t i = 0; i < counts_.size(); ++i)
    if (eligible(i, work) && estimates_[i].rate < 0.0) return explore(i, b, work);
  if (debt_ > 0.0 || batches_ - last_exploration_ < options_.min_explore_interval)
    return counts_[b];
  // The least recently run other count (the fewest threads among equals).
  std::size_t k = kNone;
  for (std::size_t i = 0; i < counts_.size(); ++i) {
    if (i == b || !eligible(i, work)) continue;
    if (k == kNone || estimates_[i].last_batch < estimates_[k].last_batch) k = i;
  }
  return k == kNone ? counts_[b] : explore(k, b, work);
}

void ThreadChooser::record(int threads, double work, double seconds) {
  if (!(work > 0.0) || !(seconds >= 0.0) || !std::isfinite(seconds / work)) return;
  const auto it = std::find(counts_.begin(), counts_.end(), threads);
  if (it == counts_.end()) return;
  const std::size_t i = std::size_t(it - counts_.begin());
  Estimate& e = estimates_[i];
  const double rate = seconds / work;
  e.rate = e.rate < 0.0 ? rate : e.rate + options_.smoothing * (rate - e.rate);
  e.last_batch = batches_++;
  if (i == exploring_) {
    if (best_seconds_ >= 0.0) debt_ += std::max(0.0, seconds - best_seconds_);
  } else {
    debt_ = std::max(0.0, debt_ - options_.explore_fraction * seconds);
  }
  exploring_ = kNone;
}

}  // namespace marangoni::kernels
