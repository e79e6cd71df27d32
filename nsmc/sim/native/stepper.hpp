// The plant step shared by the two translation units of the extension: plant_step.cpp (the
// Python Stepper type, the bench's aba_loop, the module) and closed_loop.cpp (run_loop), which
// nsmc.sim.native_build compiles side by side and links into one module.
#pragma once

#include <algorithm>
#include <cmath>
#include <iterator>
#include <string>
#include <utility>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/multibody.hpp>

namespace nsmc_native {

using Vector = Eigen::VectorXd;
using ConstRef = Eigen::Ref<const Vector>;

// nsmc.sim.plant.ABA_CONVENTION: the world-frame ABA, fewer instructions than LOCAL in this build
constexpr pinocchio::Convention kAbaConvention = pinocchio::Convention::WORLD;

enum class Integrator { rk4, euler, rosenbrock };

// The model a text (pinocchio's serialization) holds, parsed once per process (plant_step.cpp)
pinocchio::Model model_of(const std::string& text);

// The state of one plant: its model, Pinocchio's workspace and the stages of a step.
struct Stepper {
  pinocchio::Model model;
  pinocchio::Data data;
  Vector damping, friction, friction_slope, armature, stribeck;
  double v_smooth = 1.0, gamma = 1.0, stribeck_velocity = 1.0;
  bool lossless = true, has_friction = false, has_stribeck = false;
  // every joint a vector space (revolute, prismatic): q ⊕ dq is q + dq, the very bits of
  // pinocchio::integrate there (nsmc.sim.simulator.EUCLIDEAN_JOINTS), without its joint visitor
  bool vector_space = true;
  Vector q, v, tau, a1, a2, a3, a4, v2, v3, v4, dq, q_stage, q_next, tau_net, losses, jac, tanh_v, dry_v;

  // model_: the plant's model (model_of: the caller reads its sizes first, to check its arrays)
  // stribeck_: the scenario's Stribeck term S per DOF (nullptr: none), F + S e^{−(q̇/v_st)²} at the tanh
  Stepper(pinocchio::Model model_, const double* damping_, const double* friction_, double v_smooth_, double gamma_,
          const double* stribeck_ = nullptr, double stribeck_velocity_ = 1.0)
      : model(std::move(model_)), v_smooth(v_smooth_), gamma(gamma_), stribeck_velocity(stribeck_velocity_) {
    data = pinocchio::Data(model);
    for (pinocchio::JointIndex j = 1; j < static_cast<pinocchio::JointIndex>(model.njoints); ++j) {
      const std::string kind = model.joints[j].shortname();
      static const char* const euclidean[] = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
                                              "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"};
      vector_space = vector_space && std::find(std::begin(euclidean), std::end(euclidean), kind) != std::end(euclidean);
    }
    const int n = model.nv;
    armature = model.armature;  // ROS2 adds γhJ to it per step and puts it back after
    damping = Eigen::Map<const Vector>(damping_, n);
    has_friction = friction_ != nullptr;
    friction = has_friction ? Vector(Eigen::Map<const Vector>(friction_, n)) : Vector::Zero(n);
    friction_slope.resize(n);
    for (Eigen::Index i = 0; i < n; ++i) friction_slope[i] = friction[i] / v_smooth;  // Plant.friction_slope
    has_stribeck = has_friction && stribeck_ != nullptr;
    stribeck = has_stribeck ? Vector(Eigen::Map<const Vector>(stribeck_, n)) : Vector::Zero(n);
    lossless = !has_friction && (damping.array() == 0.0).all();
    for (Vector* x : {&v, &tau, &a1, &a2, &a3, &a4, &v2, &v3, &v4, &dq, &tau_net, &losses, &jac, &tanh_v, &dry_v}) x->resize(n);
    for (Vector* x : {&q, &q_stage, &q_next}) x->resize(model.nq);
  }

  // out = q ⊕ dq
  void integrate(const Vector& q_, const Vector& dq_, Vector& out) {
    if (vector_space) {
      out = q_ + dq_;
    } else {
      pinocchio::integrate(model, q_, dq_, out);
    }
  }

  // D q̇ + F tanh(q̇/v_s) into `losses` (nsmc.sim.joint_losses)
  void joint_losses(const Vector& v_) {
    losses = damping.cwiseProduct(v_);
    if (has_stribeck)  // (F + S e^{−(q̇/v_st)²}) tanh(q̇/v_s)
      for (Eigen::Index i = 0; i < losses.size(); ++i) {
        const double r = v_[i] / stribeck_velocity;
        losses[i] = losses[i] + (friction[i] + stribeck[i] * std::exp(-(r * r))) * std::tanh(v_[i] / v_smooth);
      }
    else if (has_friction)
      for (Eigen::Index i = 0; i < losses.size(); ++i) losses[i] = losses[i] + friction[i] * std::tanh(v_[i] / v_smooth);
  }

  // Plant.BAND_TOL and Plant.BAND_SPLITS: where the first stage's friction change parts from its
  // linearisation at the step's start by more than this share of the friction, two steps of h/2
  static constexpr double kBandTol = 0.1;
  static constexpr int kBandSplits = 12;

  // Plant.rosenbrock_step: ROS2, the joint losses' diagonal Jacobian J folded into the
  // armature (H + γhJ), so that aba solves each stage; the q-rows take γh k_v (see there)
  void rosenbrock(double h, int depth = 0) {
    const double gh = gamma * h;
    if (has_stribeck) {  // J's stiff part: (F + S e) / v_s sech² (Plant.rosenbrock_step)
      for (Eigen::Index i = 0; i < v.size(); ++i) {
        const double t = std::tanh(v[i] / v_smooth), r = v[i] / stribeck_velocity;
        const double dry = friction[i] + stribeck[i] * std::exp(-(r * r));
        losses[i] = damping[i] * v[i] + dry * t;
        jac[i] = damping[i] + (dry / v_smooth) * (1.0 - t * t);
        tanh_v[i] = t;  // kept for jumps_the_band
        dry_v[i] = dry;
      }
    } else if (has_friction) {
      for (Eigen::Index i = 0; i < v.size(); ++i) {
        const double t = std::tanh(v[i] / v_smooth);
        losses[i] = damping[i] * v[i] + friction[i] * t;
        jac[i] = damping[i] + friction_slope[i] * (1.0 - t * t);
        tanh_v[i] = t;  // kept for jumps_the_band
        dry_v[i] = friction[i];
      }
    } else {
      losses = damping.cwiseProduct(v);
      jac = damping;
    }
    model.armature = armature + gh * jac;
    tau_net = tau - losses;
    pinocchio::aba(model, data, ConstRef(q), ConstRef(v), ConstRef(tau_net), kAbaConvention);
    a1 = data.ddq;         // k1_v
    a3 = v + gh * a1;      // k1_q
    v2 = v + h * a1;
    if (has_friction && depth < kBandSplits && jumps_the_band()) {
      model.armature = armature;
      rosenbrock(0.5 * h, depth + 1);  // q, v: the first half's end, where the second starts
      rosenbrock(0.5 * h, depth + 1);
      return;
    }
    dq = h * a3;
    integrate(q, dq, q_stage);
    joint_losses(v2);
    tau_net = tau - losses;
    tau_net = tau_net + (2.0 * gh) * jac.cwiseProduct(a1);
    pinocchio::aba(model, data, ConstRef(q_stage), ConstRef(v2), ConstRef(tau_net), kAbaConvention);
    a2 = data.ddq - 2.0 * a1;  // k2_v
    a4 = v2 - 2.0 * a3;        // k2_q, in numpy's order: (v2 − 2 k1_q) + γh k2_v
    a4 = a4 + gh * a2;
    model.armature = armature;
    dq = h * (1.5 * a3 + 0.5 * a4);
    integrate(q, dq, q_next);
    v = v + h * (1.5 * a1 + 0.5 * a2);
    q = q_next;
  }

  // whether some joint's friction, from v to the first stage's v2, parts from J's prediction by more
  // than kBandTol of it (Plant.rosenbrock_step; J's stiff part is jac − damping; tanh_v and dry_v
  // from the step's loss loop)
  bool jumps_the_band() const {
    for (Eigen::Index i = 0; i < v.size(); ++i) {
      const double change = dry_v[i] * (std::tanh(v2[i] / v_smooth) - tanh_v[i]);
      if (std::abs(change - (jac[i] - damping[i]) * (v2[i] - v[i])) > kBandTol * dry_v[i]) return true;
    }
    return false;
  }

  // q̈ = aba(q, q̇, τ − D q̇ − F tanh(q̇/v_s)) (Plant.acceleration and nsmc.sim.joint_losses)
  void accelerate(const Vector& q_, const Vector& v_, Vector& a) {
    if (lossless) {
      pinocchio::aba(model, data, ConstRef(q_), ConstRef(v_), ConstRef(tau), kAbaConvention);
    } else {
      joint_losses(v_);
      tau_net = tau - losses;
      pinocchio::aba(model, data, ConstRef(q_), ConstRef(v_), ConstRef(tau_net), kAbaConvention);
    }
    a = data.ddq;
  }

  // Plant.step: (q, v) ← one RK4, ROS2 or semi-implicit Euler step of h with τ held
  void step(double h, Integrator integrator) {
    if (integrator == Integrator::rosenbrock) {
      rosenbrock(h);
      return;
    }
    if (integrator == Integrator::euler) {
      accelerate(q, v, a1);
      v2 = v + h * a1;
      dq = v2 * h;
      integrate(q, dq, q_next);
      v = v2;
      q = q_next;
      return;
    }
    const double half = 0.5 * h, sixth = h / 6.0;
    accelerate(q, v, a1);
    v2 = v + half * a1;
    dq = half * v;
    integrate(q, dq, q_stage);
    accelerate(q_stage, v2, a2);
    v3 = v + half * a2;
    dq = half * v2;
    integrate(q, dq, q_stage);
    accelerate(q_stage, v3, a3);
    v4 = v + h * a3;
    dq = h * v3;
    integrate(q, dq, q_stage);
    accelerate(q_stage, v4, a4);
    dq = sixth * (v + 2.0 * v2 + 2.0 * v3 + v4);
    integrate(q, dq, q_next);
    v = v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
    q = q_next;
  }
};


}  // namespace nsmc_native
