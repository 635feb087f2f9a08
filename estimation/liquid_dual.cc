#include "marangoni/estimation/liquid_dual.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SparseCore>
#include <algorithm>
#include <cmath>

namespace marangoni::estimation {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using solvers::Vec2;

// ---- Kernels ------------------------------------------------------------------

void modal_covariance_predict(Eigen::Ref<MatrixXd> P, const Eigen::Ref<const VectorXd>& t,
                              const Eigen::Ref<const VectorXd>& n, const Eigen::Ref<const MatrixXd>& Ct,
                              Eigen::Ref<MatrixXd> U) {
  const Index m = P.rows();
  U.setZero();
  for (Index j = 0; j < m; ++j) {
    const Index len = m - j;
    auto column = P.col(j).tail(len);
    // (Alg. 1 line 8) P^-_ij = t_i t_j P_ij + delta_ij n_i, i >= j: A = diag(t) is the
    // accumulated modal decay, n the accumulated process noise (diagonal Q).
    column.array() *= t.tail(len).array() * t(j);
    P(j, j) += n(j);
    // U = P^- C^T from the lower triangle: U_i += P_ij C_j (i >= j), U_j += P_ij C_i (i > j).
    U.bottomRows(len).noalias() += column * Ct.row(j);
    if (len > 1) U.row(j).noalias() += column.tail(len - 1).transpose() * Ct.bottomRows(len - 1);
  }
}

void low_rank_joseph_factors(const Eigen::Ref<const MatrixXd>& U, const Eigen::Ref<const MatrixXd>& K,
                             const Eigen::Ref<const MatrixXd>& Ct, const Eigen::Ref<const MatrixXd>& R,
                             MatrixXd* L, MatrixXd* G) {
  const Index m = U.rows(), r = U.cols();
  const MatrixXd CU = Ct.transpose() * U;  // C P C^T, r x r
  L->resize(m, 2 * r);
  G->resize(m, 2 * r);
  // W = (I - K C) P C^T = U - K (C U)^T; P+ = P - K U^T - W K^T + K R K^T.
  L->leftCols(r) = K;
  L->rightCols(r) = K * CU.transpose() - U;  // -W
  G->leftCols(r) = K * R - U;               // rows (R K^T - U^T)^T, R symmetric
  G->rightCols(r) = K;
}

void add_low_rank_lower(Eigen::Ref<MatrixXd> P, const Eigen::Ref<const MatrixXd>& L,
                        const Eigen::Ref<const MatrixXd>& G) {
  const Index m = P.rows();
  for (Index j = 0; j < m; ++j) {
    const Index len = m - j;
    P.col(j).tail(len).noalias() += L.bottomRows(len) * G.row(j).transpose();
  }
}

void low_rank_joseph_update(Eigen::Ref<MatrixXd> P, const Eigen::Ref<const MatrixXd>& U,
                            const Eigen::Ref<const MatrixXd>& K, const Eigen::Ref<const MatrixXd>& Ct,
                            const Eigen::Ref<const MatrixXd>& R, MatrixXd* L, MatrixXd* G) {
  low_rank_joseph_factors(U, K, Ct, R, L, G);
  add_low_rank_lower(P, *L, *G);
}

MatrixXd dense_covariance_predict(const MatrixXd& A, const MatrixXd& P, const MatrixXd& Q) {
  return A * P * A.transpose() + Q;
}

MatrixXd dense_joseph_update(const MatrixXd& P, const MatrixXd& K, const MatrixXd& C, const MatrixXd& R) {
  const MatrixXd I_KC = MatrixXd::Identity(P.rows(), P.cols()) - K * C;
  return I_KC * P * I_KC.transpose() + K * R * K.transpose();
}

ModalFactors modal_factors(solvers::ModalStep rule, double alpha, double lambda, double dt) {
  ModalFactors f{};
  if (rule == solvers::ModalStep::kCrankNicolson) {
    // (2.71) per mode: (1 + s) a1 = (1 - s) a0 + dt/2 (f0 + f1), s = dt/2 alpha lambda.
    const double h = 0.5 * dt, s = h * alpha * lambda, den = 1.0 + s;
    f.decay = (1.0 - s) / den;
    f.gain = h / den;
    f.decay_alpha = -2.0 * h * lambda / (den * den);
    f.gain_alpha = -h * h * lambda / (den * den);
    return f;
  }
  // Exact for the mean load: a1 = e^{-x} a0 + (1 - e^{-x}) / (alpha lambda) (f0 + f1) / 2,
  // x = alpha lambda dt (the SpectralThermalModel's kExponential).
  const double rate = alpha * lambda, x = rate * dt, e = std::exp(-x);
  f.decay = e;
  f.gain = 0.5 * -std::expm1(-x) / rate;
  f.decay_alpha = -lambda * dt * e;
  // d gain / d alpha = (0.5 / alpha)(dt / x)[x e^{-x} + expm1(-x)]; the bracket
  // by its series -x^2/2 + x^3/3 - x^4/8 + x^5/30 where it cancels.
  const double bracket = x < 1e-3 ? x * x * (-0.5 + x * (1.0 / 3.0 + x * (-0.125 + x / 30.0)))
                                  : x * e + std::expm1(-x);
  f.gain_alpha = 0.5 / alpha * (dt / x) * bracket;
  return f;
}

namespace {

bool finite(const Vec2& v) { return std::isfinite(v.x()) && std::isfinite(v.y()); }

MatrixXd repaired(const MatrixXd& P, double floor) {
  const MatrixXd sym = 0.5 * (P + P.transpose());
  Eigen::SelfAdjointEigenSolver<MatrixXd> eig(sym);
  VectorXd values = eig.eigenvalues();
  const double clip = floor * std::max(1.0, values.maxCoeff());
  values = values.cwiseMax(clip);
  return eig.eigenvectors() * values.asDiagonal() * eig.eigenvectors().transpose();
}

}  // namespace

// ---- The two bases ---------------------------------------------------------------

namespace internal {

// The state filter's half of Algorithm 5 on one basis: mean, the parameter
// sensitivities of the mean since the last update, covariance, measurement rows.
class LiquidBasis {
 public:
  virtual ~LiquidBasis() = default;
  virtual void step(double dt, const Vec2& from, const Vec2& to, double p0, double p1,
                    const Eigen::Vector2d& parameters) = 0;
  // Ct (n x 2): the columns c_x, c_y of the gradient at x; c (n): the value at x.
  virtual void gradient_rows(const Vec2& x, Eigen::Ref<MatrixXd> Ct) const = 0;
  virtual void value_row(const Vec2& x, Eigen::Ref<VectorXd> c) const = 0;
  // Lines 9-11 of Algorithm 1 with the innovation s and rows Ct; fills S.
  virtual StepStatus correct(const MatrixXd& Ct, const VectorXd& s, const MatrixXd& R, MatrixXd* S,
                             MatrixXd* K, std::string* message) = 0;
  virtual MatrixXd covariance() = 0;  // full, symmetric
  virtual void set_covariance(const MatrixXd& P) = 0;
  // C P C^T for the rows Ct.
  virtual MatrixXd project(const MatrixXd& Ct) = 0;

  VectorXd mean, sensitivity_alpha, sensitivity_beta;
  LiquidDualOptions options;
  int corrections = 0;
};

namespace {

// Gain, Kalman style: K = U S^-1 with S = C P^- C^T + R, checked.
bool gain(const MatrixXd& U, const MatrixXd& Ct, const MatrixXd& R, MatrixXd* S, MatrixXd* K) {
  *S = Ct.transpose() * U + R;
  *S = 0.5 * (*S + S->transpose());
  Eigen::LLT<MatrixXd> llt(*S);
  if (llt.info() != Eigen::Success || !S->allFinite()) return false;
  *K = llt.solve(U.transpose()).transpose();
  return K->allFinite();
}

class ModalBasis final : public LiquidBasis {
 public:
  ModalBasis(std::unique_ptr<solvers::SpectralThermalModel> model, const LiquidDualOptions& opts,
             double state_sigma)
      : model_(std::move(model)) {
    options = opts;
    const std::size_t m = model_->modes().size();
    const auto lambda = model_->eigenvalues();
    lambda_ = Eigen::Map<const VectorXd>(lambda.data(), Index(m));
    mean = Eigen::Map<const VectorXd>(model_->modes().data(), Index(m));
    sensitivity_alpha = VectorXd::Zero(Index(m));
    sensitivity_beta = VectorXd::Zero(Index(m));
    P_ = MatrixXd::Identity(Index(m), Index(m)) * (state_sigma * state_sigma);
    decay_product_ = VectorXd::Ones(Index(m));
    noise_sum_ = VectorXd::Zero(Index(m));
    load_scale_ = model_->liquid().absorption / model_->liquid().heat_capacity();
  }

  void step(double dt, const Vec2& from, const Vec2& to, double p0, double p1,
            const Eigen::Vector2d& parameters) override {
    const Index m = mean.size();
    if (dt != cached_dt_ || parameters[kDiffusivity] != cached_alpha_) {
      factors_.resize(std::size_t(m));
      for (Index i = 0; i < m; ++i)
        factors_[std::size_t(i)] =
            modal_factors(model_->options().time_step, parameters[kDiffusivity], lambda_[i], dt);
      cached_dt_ = dt;
      cached_alpha_ = parameters[kDiffusivity];
    }
    if (!(from == load_position_) || load_from_.size() == 0) load_from_ = unit_load(from);
    const VectorXd load_to = to == from ? load_from_ : unit_load(to);
    const double beta = parameters[kHeatingGain], q = options.process_noise * dt;
    for (Index i = 0; i < m; ++i) {
      const ModalFactors& f = factors_[std::size_t(i)];
      const double u = load_from_[i] * p0 + load_to[i] * p1;  // W per unit gain
      const double a0 = mean[i];
      mean[i] = f.decay * a0 + f.gain * beta * u;
      // Tangent-linear: d a1/d alpha and d a1/d p~_beta, exact for this step.
      sensitivity_alpha[i] = f.decay * sensitivity_alpha[i] + f.decay_alpha * a0 + f.gain_alpha * beta * u;
      sensitivity_beta[i] = f.decay * sensitivity_beta[i] + f.gain * u;
      // The covariance's prediction, accumulated: P^- = T P T + diag(N) with
      // T = prod decay and N_i = sum over the steps of (later decays)^2 q dt.
      decay_product_[i] *= f.decay;
      noise_sum_[i] = f.decay * f.decay * noise_sum_[i] + q;
    }
    load_from_ = load_to;
    load_position_ = to;
  }

  void gradient_rows(const Vec2& x, Eigen::Ref<MatrixXd> Ct) const override {
    model_->gradient_functional(x, {Ct.col(0).data(), std::size_t(Ct.rows())},
                                {Ct.col(1).data(), std::size_t(Ct.rows())});
  }
  void value_row(const Vec2& x, Eigen::Ref<VectorXd> c) const override {
    model_->value_functional(x, {c.data(), std::size_t(c.size())});
  }

  StepStatus correct(const MatrixXd& Ct, const VectorXd& s, const MatrixXd& R, MatrixXd* S,
                     MatrixXd* gain_out, std::string* message) override {
    MatrixXd& K = *gain_out;
    predict_covariance(Ct);
    if (!gain(U_, Ct, R, S, &K)) {
      *message = "innovation covariance C P^- C^T + R not positive definite: prediction only";
      return StepStatus::kNotPositiveDefinite;
    }
    low_rank_joseph_factors(U_, K, Ct, R, &L_, &G_);
    // The new diagonal before any write: O(m r).
    const VectorXd diagonal = P_.diagonal() + L_.cwiseProduct(G_).rowwise().sum();
    const bool diagonal_ok = diagonal.allFinite() && (diagonal.array() > 0.0).all();
    const bool refuse = options.covariance_policy == CovariancePolicy::kRefuse;
    if (!diagonal_ok && refuse) {
      *message = "corrected covariance has a non-positive or non-finite diagonal: correction refused";
      return StepStatus::kNotPositiveDefinite;
    }
    ++corrections;
    const bool full = options.full_check_every > 0 && corrections % options.full_check_every == 0;
    MatrixXd backup;
    if (full && refuse) backup = P_;
    add_low_rank_lower(P_, L_, G_);
    StepStatus status = StepStatus::kOk;
    if (!diagonal_ok || (full && Eigen::LLT<MatrixXd, Eigen::Lower>(P_).info() != Eigen::Success)) {
      if (refuse) {
        P_ = backup;
        *message = "corrected covariance not positive definite (LLT): correction refused";
        return StepStatus::kNotPositiveDefinite;
      }
      set_covariance(repaired(covariance(), options.min_eigenvalue));
      *message = "corrected covariance not positive definite: repaired (eigenvalues clipped)";
      status = StepStatus::kRepaired;
    }
    mean += K * s;
    return status;
  }

  MatrixXd covariance() override {
    predict_covariance(MatrixXd(mean.size(), 0));
    return P_.selfadjointView<Eigen::Lower>();
  }
  void set_covariance(const MatrixXd& P) override {
    P_ = P;
    decay_product_.setOnes();
    noise_sum_.setZero();
  }
  MatrixXd project(const MatrixXd& Ct) override {
    predict_covariance(Ct);
    return Ct.transpose() * U_;
  }

 private:
  // Applies the accumulated prediction (one O(m^2 r) pass) and sets U_ = P^- Ct.
  void predict_covariance(const MatrixXd& Ct) {
    U_.resize(mean.size(), Ct.cols());
    modal_covariance_predict(P_, decay_product_, noise_sum_, Ct, U_);
    decay_product_.setOnes();
    noise_sum_.setZero();
  }
  VectorXd unit_load(const Vec2& x) const {
    // Phi^T n(x) per watt: the model's modal load without beta / (rho c_p).
    std::vector<double> gx, gy;
    model_->modal_load_factors(x, &gx, &gy);
    const std::size_t px = model_->modes_x(), py = model_->modes_y();
    VectorXd u(Index(px * py));
    for (std::size_t q = 0; q < py; ++q)
      for (std::size_t p = 0; p < px; ++p) u[Index(q * px + p)] = gx[p] / load_scale_ * gy[q];
    return u;
  }

  std::unique_ptr<solvers::SpectralThermalModel> model_;
  VectorXd lambda_;
  MatrixXd P_;  // lower triangle holds the covariance, K^2 m^2
  VectorXd decay_product_, noise_sum_;
  double load_scale_ = 1.0;
  std::vector<ModalFactors> factors_;
  double cached_dt_ = -1.0, cached_alpha_ = -1.0;
  VectorXd load_from_;
  Vec2 load_position_ = Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
  MatrixXd U_, L_, G_;  // workspace
};

class NodalBasis final : public LiquidBasis {
 public:
  NodalBasis(std::unique_ptr<solvers::FeThermalModel> model, const LiquidDualOptions& opts,
             double state_sigma, const solvers::LiquidProperties& reference)
      : model_(std::move(model)), reference_(reference) {
    options = opts;
    const Index n = Index(model_->mesh().free_count());
    mass_ = MatrixXd(model_->mesh().mass());
    stiffness_ = MatrixXd(model_->mesh().stiffness());
    mass_inverse_ = mass_.llt().solve(MatrixXd::Identity(n, n));
    mean = VectorXd::Zero(n);
    sensitivity_alpha = VectorXd::Zero(n);
    sensitivity_beta = VectorXd::Zero(n);
    P_ = state_sigma * state_sigma * mass_inverse_;
  }

  void step(double dt, const Vec2& from, const Vec2& to, double p0, double p1,
            const Eigen::Vector2d& parameters) override {
    const double h = 0.5 * dt, alpha = parameters[kDiffusivity], beta = parameters[kHeatingGain];
    if (dt != cached_dt_ || alpha != cached_alpha_) {
      // (3.55) divided by l_z rho c_p: (Mbar + h alpha Kbar) w1 = (Mbar - h alpha Kbar) w0 + ...
      left_ = Eigen::LLT<MatrixXd>(mass_ + h * alpha * stiffness_);
      A_ = left_.solve(mass_ - h * alpha * stiffness_);  // O(n^3)
      cached_dt_ = dt;
      cached_alpha_ = alpha;
    }
    const VectorXd unit = h * left_.solve(unit_load(from) * p0 + unit_load(to) * p1);
    const VectorXd w0 = mean;
    mean = A_ * w0 + beta * unit;
    // d/d alpha of the step: -h L^-1 Kbar (w0 + w1); d/d p~_beta: L^-1 h (n0 p0 + n1 p1).
    sensitivity_alpha = A_ * sensitivity_alpha - h * left_.solve(stiffness_ * (w0 + mean));
    sensitivity_beta = A_ * sensitivity_beta + unit;
    P_ = dense_covariance_predict(A_, P_, options.process_noise * dt * mass_inverse_);  // O(n^3)
  }

  void gradient_rows(const Vec2& x, Eigen::Ref<MatrixXd> Ct) const override {
    Ct.setZero();
    // The gradient reads at most the 4 x 4 nodes around x: probe each with a unit field.
    const auto& mesh = model_->mesh();
    std::size_t ei, ej;
    double u, v;
    if (!mesh.locate(x, &ei, &ej, &u, &v)) return;
    std::vector<double> e(mesh.free_count(), 0.0);
    for (std::size_t i = ei > 0 ? ei - 1 : 0; i <= ei + 2; ++i)
      for (std::size_t j = ej > 0 ? ej - 1 : 0; j <= ej + 2; ++j) {
        if (i == 0 || j == 0 || i >= mesh.nx() || j >= mesh.ny()) continue;
        const std::size_t k = (j - 1) * (mesh.nx() - 1) + (i - 1);
        e[k] = 1.0;
        const Vec2 g = model_->gradient_of(e, x);
        e[k] = 0.0;
        Ct(Index(k), 0) = g.x();
        Ct(Index(k), 1) = g.y();
      }
  }
  void value_row(const Vec2& x, Eigen::Ref<VectorXd> c) const override {
    c.setZero();
    const auto& mesh = model_->mesh();
    std::size_t ei, ej;
    double u, v;
    if (!mesh.locate(x, &ei, &ej, &u, &v)) return;
    std::vector<double> e(mesh.free_count(), 0.0);
    for (std::size_t i = ei; i <= ei + 1; ++i)
      for (std::size_t j = ej; j <= ej + 1; ++j) {
        if (i == 0 || j == 0 || i >= mesh.nx() || j >= mesh.ny()) continue;
        const std::size_t k = (j - 1) * (mesh.nx() - 1) + (i - 1);
        e[k] = 1.0;
        c[Index(k)] = mesh.value_at(e, x);
        e[k] = 0.0;
      }
  }

  StepStatus correct(const MatrixXd& Ct, const VectorXd& s, const MatrixXd& R, MatrixXd* S,
                     MatrixXd* gain_out, std::string* message) override {
    MatrixXd& K = *gain_out;
    const MatrixXd U = P_ * Ct;
    if (!gain(U, Ct, R, S, &K)) {
      *message = "innovation covariance C P^- C^T + R not positive definite: prediction only";
      return StepStatus::kNotPositiveDefinite;
    }
    // The dense Joseph form (O(n^3)), symmetrised, checked by LLT at every update.
    MatrixXd next = dense_joseph_update(P_, K, Ct.transpose(), R);
    next = 0.5 * (next + next.transpose());
    ++corrections;
    StepStatus status = StepStatus::kOk;
    if (!next.allFinite() || Eigen::LLT<MatrixXd>(next).info() != Eigen::Success) {
      if (options.covariance_policy == CovariancePolicy::kRefuse) {
        *message = "corrected covariance not positive definite (LLT): correction refused";
        return StepStatus::kNotPositiveDefinite;
      }
      next = repaired(next, options.min_eigenvalue);
      *message = "corrected covariance not positive definite: repaired (eigenvalues clipped)";
      status = StepStatus::kRepaired;
    }
    P_ = std::move(next);
    mean += K * s;
    return status;
  }
  MatrixXd covariance() override { return P_; }
  void set_covariance(const MatrixXd& P) override { P_ = P; }
  MatrixXd project(const MatrixXd& Ct) override { return Ct.transpose() * P_ * Ct; }

 private:
  VectorXd unit_load(const Vec2& x) const {
    // The FE load per watt without beta l_z (load_at carries the reference's).
    VectorXd f = VectorXd::Zero(mean.size());
    const double scale = 1.0 / (reference_.absorption * reference_.thickness);
    for (const auto& [i, value] : model_->load_at(x)) f[i] += value * scale;
    return f;
  }

  std::unique_ptr<solvers::FeThermalModel> model_;
  solvers::LiquidProperties reference_;
  MatrixXd mass_, stiffness_, mass_inverse_, A_, P_;
  Eigen::LLT<MatrixXd> left_;
  double cached_dt_ = -1.0, cached_alpha_ = -1.0;
};

}  // namespace
}  // namespace internal

// ---- The dual estimator -----------------------------------------------------------

namespace {

std::string check_prior(const LiquidPrior& prior, const LiquidDualOptions& options) {
  if (!prior.parameters.allFinite() || !(prior.parameters.array() > 0.0).all())
    return "prior parameters (alpha m^2/s, beta/(rho c_p) m^2 K/J) must be finite and > 0";
  if (!prior.parameter_sigma.allFinite() || !(prior.parameter_sigma.array() > 0.0).all())
    return "prior parameter standard deviations must be finite and > 0";
  if (!std::isfinite(prior.state_sigma) || prior.state_sigma < 0.0)
    return "prior state standard deviation must be finite and >= 0 (K m)";
  if (!std::isfinite(options.process_noise) || options.process_noise < 0.0)
    return "process_noise must be finite and >= 0 ((K m)^2/s)";
  if (!options.parameter_noise.allFinite() || (options.parameter_noise.array() < 0.0).any())
    return "parameter_noise must be finite and >= 0";
  if (!(options.parameter_floor > 0.0 && options.parameter_floor < 1.0))
    return "parameter_floor must be in (0, 1)";
  return {};
}

}  // namespace

LiquidDualEstimator::~LiquidDualEstimator() = default;

std::unique_ptr<LiquidDualEstimator> LiquidDualEstimator::CreateModal(
    const solvers::SpectralThermalModel& basis, const LiquidDualOptions& options,
    const LiquidPrior& prior, std::string* error) {
  if (const std::string why = check_prior(prior, options); !why.empty()) {
    *error = why;
    return nullptr;
  }
  std::unique_ptr<solvers::SpectralThermalModel> copy(
      static_cast<solvers::SpectralThermalModel*>(basis.clone().release()));
  std::unique_ptr<LiquidDualEstimator> e(new LiquidDualEstimator());
  e->options_ = options;
  e->basis_ = std::make_unique<internal::ModalBasis>(std::move(copy), options, prior.state_sigma);
  e->parameters_ = prior.parameters;
  e->parameter_covariance_ = prior.parameter_sigma.cwiseAbs2().asDiagonal();
  e->floor_ = options.parameter_floor * prior.parameters;
  e->time_ = e->time_of_update_ = basis.time();
  return e;
}

std::unique_ptr<LiquidDualEstimator> LiquidDualEstimator::CreateNodal(
    const solvers::LaserBeam& beam, const solvers::Box& domain, const solvers::FeOptions& fe,
    const LiquidDualOptions& options, const LiquidPrior& prior, std::string* error) {
  if (const std::string why = check_prior(prior, options); !why.empty()) {
    *error = why;
    return nullptr;
  }
  const solvers::LiquidProperties reference;
  auto model = solvers::FeThermalModel::Create(reference, beam, domain, fe, error);
  if (!model) return nullptr;
  if (model->mesh().free_count() > options.max_nodal_unknowns) {
    *error = "the nodal filter is dense (O(n^2) memory, O(n^3) per step): " +
             std::to_string(model->mesh().free_count()) + " free nodes exceed max_nodal_unknowns = " +
             std::to_string(options.max_nodal_unknowns) + "; use CreateModal";
    return nullptr;
  }
  std::unique_ptr<LiquidDualEstimator> e(new LiquidDualEstimator());
  e->options_ = options;
  e->basis_ = std::make_unique<internal::NodalBasis>(std::move(model), options, prior.state_sigma, reference);
  e->parameters_ = prior.parameters;
  e->parameter_covariance_ = prior.parameter_sigma.cwiseAbs2().asDiagonal();
  e->floor_ = options.parameter_floor * prior.parameters;
  return e;
}

StepStatus LiquidDualEstimator::predict(double dt, const Vec2& from, const Vec2& to, double p0,
                                        double p1) {
  if (!(dt > 0.0) || !std::isfinite(dt) || !finite(from) || !finite(to) || !std::isfinite(p0) ||
      !std::isfinite(p1)) {
    last_ = {};
    last_.status = last_.parameter_status = StepStatus::kNonFinite;
    last_.message = "predict: dt must be finite and > 0, laser positions and powers finite";
    return StepStatus::kNonFinite;
  }
  basis_->step(dt, from, to, p0, p1, parameters_);
  time_ += dt;
  return StepStatus::kOk;
}

const LiquidDualSummary& LiquidDualEstimator::update(const LiquidMeasurement& z) {
  last_ = {};
  auto fail = [&](StepStatus status, const std::string& why) -> const LiquidDualSummary& {
    last_.status = last_.parameter_status = status;
    last_.message = why;
    return last_;
  };
  const bool has_gradient = finite(z.gradient);
  std::size_t temperatures = 0;
  if (z.temperatures.size() != z.sensors.size())
    return fail(StepStatus::kDimensionMismatch, "one temperature per sensor");
  for (std::size_t i = 0; i < z.sensors.size(); ++i) {
    if (!finite(z.sensors[i])) return fail(StepStatus::kNonFinite, "a sensor position is not finite");
    if (std::isfinite(z.temperatures[i])) ++temperatures;
  }
  if (has_gradient) {
    if (!finite(z.droplet)) return fail(StepStatus::kNonFinite, "droplet position not finite");
    if (!z.gradient_covariance.allFinite() ||
        Eigen::LLT<Eigen::Matrix2d>(z.gradient_covariance).info() != Eigen::Success)
      return fail(StepStatus::kNonFinite, "gradient covariance R not finite or not positive definite");
  }
  if (temperatures > 0 && !(std::isfinite(z.temperature_variance) && z.temperature_variance > 0.0))
    return fail(StepStatus::kNonFinite, "temperature variance must be finite and > 0 (K^2)");

  const Index n = Index(basis_->mean.size()), r = Index((has_gradient ? 2 : 0) + temperatures);
  const double elapsed = time_ - time_of_update_;
  if (r == 0) {  // prediction only; the sensitivities keep their anchor
    parameter_covariance_ += Eigen::Matrix2d(options_.parameter_noise.asDiagonal()) * elapsed;
    time_of_update_ = time_;
    last_.status = last_.parameter_status = StepStatus::kMissing;
    last_.message = "no finite measurement: prediction only";
    return last_;
  }
  // Alg. 5 line 3: C = C_w(z^_k) (gradient rows, then the sensors' values).
  MatrixXd Ct = MatrixXd::Zero(n, r), R = MatrixXd::Zero(r, r);
  VectorXd y(r);
  Index row = 0;
  if (has_gradient) {
    basis_->gradient_rows(z.droplet, Ct.leftCols(2));
    y.head(2) = z.gradient;
    R.topLeftCorner(2, 2) = 0.5 * (z.gradient_covariance + z.gradient_covariance.transpose());
    row = 2;
  }
  for (std::size_t i = 0; i < z.sensors.size(); ++i) {
    if (!std::isfinite(z.temperatures[i])) continue;
    basis_->value_row(z.sensors[i], Ct.col(row));
    y[row] = z.temperatures[i];
    R(row, row) = z.temperature_variance;
    ++row;
  }
  // The innovation against the prior mean C w^-_k = h(p~_{k-1}) (line 6's d plus
  // C^p p~), and the parameter Jacobian H = C dw_k/dp~ (line 5), both before line 4
  // moves the state.
  const VectorXd innovation = y - Ct.transpose() * basis_->mean;
  MatrixXd H(r, 2);
  H.col(0) = Ct.transpose() * basis_->sensitivity_alpha;
  H.col(1) = Ct.transpose() * basis_->sensitivity_beta;

  MatrixXd S, K;
  last_.status = basis_->correct(Ct, innovation, R, &S, &K, &last_.message);
  last_.innovation.innovation = innovation;
  last_.innovation.dof = int(r);
  last_.innovation.covariance = S;
  if (!(last_.status == StepStatus::kOk || last_.status == StepStatus::kRepaired)) {
    last_.parameter_status = last_.status;  // the state kept its prediction: no parameter step
    return last_;
  }
  last_.innovation.nis = innovation.dot(Eigen::LLT<MatrixXd>(S).solve(innovation));
  // Lines 5-7: the parameter EKF, P^p += Q^p elapsed, then the update.
  parameter_covariance_ += Eigen::Matrix2d(options_.parameter_noise.asDiagonal()) * elapsed;
  time_of_update_ = time_;
  const bool ok = parameter_update(innovation, H,
                                   options_.parameter_measurement == ParameterNoise::kInnovation ? S : R);
  last_.parameter_status = ok ? StepStatus::kOk : StepStatus::kNotPositiveDefinite;
  if (!ok && last_.message.empty())
    last_.message = "parameter innovation covariance H P^p H^T + R^p not positive definite";
  if (options_.sensitivity == ParameterSensitivity::kTrajectory) {
    // d w^+/dp~ = (I - K C) d w^-/dp~ (K held fixed): O(n r).
    basis_->sensitivity_alpha -= K * H.col(0);
    basis_->sensitivity_beta -= K * H.col(1);
  } else {  // Algorithm 5: the next measurement starts from this state, held fixed
    basis_->sensitivity_alpha.setZero();
    basis_->sensitivity_beta.setZero();
  }
  ++updates_;
  return last_;
}

bool LiquidDualEstimator::parameter_update(const VectorXd& innovation, const MatrixXd& H,
                                           const MatrixXd& noise) {
  const Eigen::Matrix2d& P = parameter_covariance_;
  MatrixXd S = H * P * H.transpose() + noise;
  S = 0.5 * (S + S.transpose());
  Eigen::LLT<MatrixXd> llt(S);
  if (llt.info() != Eigen::Success || !S.allFinite()) return false;
  const MatrixXd K = llt.solve(H * P).transpose();  // P H^T S^-1, 2 x r
  const Eigen::Vector2d next = parameters_ + K * innovation;
  const Eigen::Matrix2d I_KH = Eigen::Matrix2d::Identity() - K * H;
  Eigen::Matrix2d next_covariance = I_KH * P * I_KH.transpose() + K * noise * K.transpose();
  next_covariance = 0.5 * (next_covariance + next_covariance.transpose());
  if (!next.allFinite() || !next_covariance.allFinite()) return false;
  parameters_ = next.cwiseMax(floor_);
  parameter_covariance_ = next_covariance;
  last_.parameter_innovation.innovation = innovation;
  last_.parameter_innovation.covariance = S;
  last_.parameter_innovation.nis = innovation.dot(llt.solve(innovation));
  last_.parameter_innovation.dof = int(innovation.size());
  return true;
}

const Eigen::VectorXd& LiquidDualEstimator::state() const { return basis_->mean; }
Eigen::MatrixXd LiquidDualEstimator::state_covariance() { return basis_->covariance(); }
void LiquidDualEstimator::set_state_covariance(const Eigen::MatrixXd& P) { basis_->set_covariance(P); }
std::size_t LiquidDualEstimator::dimension() const { return std::size_t(basis_->mean.size()); }

Vec2 LiquidDualEstimator::gradient_at(const Vec2& x) const {
  MatrixXd Ct(basis_->mean.size(), 2);
  basis_->gradient_rows(x, Ct);
  return Ct.transpose() * basis_->mean;
}

double LiquidDualEstimator::temperature_at(const Vec2& x) const {
  VectorXd c(basis_->mean.size());
  basis_->value_row(x, c);
  return c.dot(basis_->mean);
}

Eigen::Matrix2d LiquidDualEstimator::gradient_covariance(const Vec2& x) {
  MatrixXd Ct(basis_->mean.size(), 2);
  basis_->gradient_rows(x, Ct);
  return basis_->project(Ct);
}

}  // namespace marangoni::estimation
