// A sparse Cholesky factorisation A = L L^T behind a small interface, so that
// exactly one translation unit (sparse_cholesky_cholmod.cc) includes CHOLMOD.
// Factorise once, then solve many times with reused workspace (Eigen's
// CholmodSupport allocates and copies on every solve; this does not).
#pragma once

#include <Eigen/SparseCore>
#include <memory>
#include <string>

namespace marangoni::solvers {

struct CholeskyOptions {
  enum class Ordering { kAmd, kMetis, kNatural, kBest };
  Ordering ordering = Ordering::kAmd;
  // Simplicial (true) or supernodal (false) factor. Simplicial solves are
  // faster for the solve-dominated 2-D loops here (DESIGN.md: ~2x at 16k).
  bool simplicial = true;
};

struct CholeskySummary {
  long rows = 0;
  long factor_nonzeros = 0;   // nnz(L)
  std::string ordering;       // the ordering CHOLMOD used
  bool simplicial = true;
  double analyse_seconds = 0.0;
  double factorise_seconds = 0.0;
  double factor_bytes = 0.0;  // memory of L
};

class SparseCholesky {
 public:
  virtual ~SparseCholesky() = default;
  // Factorises the symmetric positive definite `a` (its lower triangle is
  // read). Returns nullptr and sets *error when it is not positive definite.
  static std::unique_ptr<SparseCholesky> Create(const Eigen::SparseMatrix<double>& a,
                                                const CholeskyOptions& options,
                                                std::string* error);
  // Solves A X = B for `columns` right-hand sides stored column-major with
  // leading dimension rows(); b and x may not alias.
  virtual void solve(const double* b, double* x, int columns) = 0;
  virtual const CholeskySummary& summary() const = 0;
};

}  // namespace marangoni::solvers
