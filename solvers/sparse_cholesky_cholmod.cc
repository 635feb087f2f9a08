// The only file that includes CHOLMOD.
#include <suitesparse/cholmod.h>

#include <chrono>
#include <cstring>

#include "marangoni/solvers/sparse_cholesky.h"

namespace marangoni::solvers {
namespace {

class CholmodCholesky final : public SparseCholesky {
 public:
  CholmodCholesky() { cholmod_start(&common_); }
  ~CholmodCholesky() override {
    for (cholmod_dense** d : {&b_, &x_, &y_, &e_})
      if (*d) cholmod_free_dense(d, &common_);
    if (factor_) cholmod_free_factor(&factor_, &common_);
    cholmod_finish(&common_);
  }

  bool init(const Eigen::SparseMatrix<double>& a, const CholeskyOptions& o, std::string* error) {
    common_.supernodal = o.simplicial ? CHOLMOD_SIMPLICIAL : CHOLMOD_SUPERNODAL;
    common_.final_ll = 1;  // keep L L^T (not L D L^T): the solve is two triangular sweeps
    switch (o.ordering) {
      case CholeskyOptions::Ordering::kAmd:
        common_.nmethods = 1;
        common_.method[0].ordering = CHOLMOD_AMD;
        common_.postorder = 1;
        break;
      case CholeskyOptions::Ordering::kMetis:
        common_.nmethods = 1;
        common_.method[0].ordering = CHOLMOD_METIS;
        break;
      case CholeskyOptions::Ordering::kNatural:
        common_.nmethods = 1;
        common_.method[0].ordering = CHOLMOD_NATURAL;
        common_.postorder = 0;
        break;
      case CholeskyOptions::Ordering::kBest:
        common_.nmethods = 0;  // CHOLMOD tries AMD (and METIS) and keeps the best
        break;
    }
    // The lower triangle of `a` as a CHOLMOD matrix (stype -1).
    Eigen::SparseMatrix<double> lower = a.triangularView<Eigen::Lower>();
    lower.makeCompressed();
    cholmod_sparse* m = cholmod_allocate_sparse(std::size_t(lower.rows()), std::size_t(lower.cols()),
                                                std::size_t(lower.nonZeros()), 1, 1, -1, CHOLMOD_REAL,
                                                &common_);
    if (!m) {
      *error = "CHOLMOD could not allocate the matrix";
      return false;
    }
    std::memcpy(m->p, lower.outerIndexPtr(), sizeof(int) * std::size_t(lower.cols() + 1));
    std::memcpy(m->i, lower.innerIndexPtr(), sizeof(int) * std::size_t(lower.nonZeros()));
    std::memcpy(m->x, lower.valuePtr(), sizeof(double) * std::size_t(lower.nonZeros()));
    const auto t0 = std::chrono::steady_clock::now();
    factor_ = cholmod_analyze(m, &common_);
    const auto t1 = std::chrono::steady_clock::now();
    const int ok = factor_ ? cholmod_factorize(m, factor_, &common_) : 0;
    const auto t2 = std::chrono::steady_clock::now();
    cholmod_free_sparse(&m, &common_);
    if (!ok || common_.status == CHOLMOD_NOT_POSDEF) {
      *error = "the matrix is not positive definite";
      return false;
    }
    summary_.rows = long(a.rows());
    summary_.simplicial = !factor_->is_super;
    summary_.analyse_seconds = std::chrono::duration<double>(t1 - t0).count();
    summary_.factorise_seconds = std::chrono::duration<double>(t2 - t1).count();
    summary_.factor_nonzeros = long(common_.lnz);
    summary_.factor_bytes = double(common_.lnz) * (sizeof(double) + sizeof(int));
    switch (factor_->ordering) {
      case CHOLMOD_NATURAL: summary_.ordering = "natural"; break;
      case CHOLMOD_AMD: summary_.ordering = "amd"; break;
      case CHOLMOD_METIS: summary_.ordering = "metis"; break;
      case CHOLMOD_NESDIS: summary_.ordering = "nesdis"; break;
      case CHOLMOD_COLAMD: summary_.ordering = "colamd"; break;
      default: summary_.ordering = "other"; break;
    }
    return true;
  }

  void solve(const double* b, double* x, int columns) override {
    const std::size_t n = std::size_t(summary_.rows), k = std::size_t(columns);
    if (!b_ || b_->ncol != k) {
      if (b_) cholmod_free_dense(&b_, &common_);
      b_ = cholmod_allocate_dense(n, k, n, CHOLMOD_REAL, &common_);
    }
    std::memcpy(b_->x, b, sizeof(double) * n * k);
    // X, Y and E are reused from call to call (allocated on the first).
    cholmod_solve2(CHOLMOD_A, factor_, b_, nullptr, &x_, nullptr, &y_, &e_, &common_);
    std::memcpy(x, x_->x, sizeof(double) * n * k);
  }

  const CholeskySummary& summary() const override { return summary_; }

 private:
  cholmod_common common_{};
  cholmod_factor* factor_ = nullptr;
  cholmod_dense *b_ = nullptr, *x_ = nullptr, *y_ = nullptr, *e_ = nullptr;
  CholeskySummary summary_;
};

}  // namespace

std::unique_ptr<SparseCholesky> SparseCholesky::Create(const Eigen::SparseMatrix<double>& a,
                                                       const CholeskyOptions& options,
                                                       std::string* error) {
  auto c = std::make_unique<CholmodCholesky>();
  if (!c->init(a, options, error)) return nullptr;
  return c;
}

}  // namespace marangoni::solvers
