// The attempt handling of an initialisation that runs over a stream (AutoInitSequence,
// LayoutInitSequence): an initialiser is made with the first frame of an attempt and fed frame by
// frame; once it is ready it is run once. A run that throws is a failed attempt: the error is kept
// and the next frame starts a new attempt (a live graph keeps trying); a run that succeeds ends
// the sequence.
#pragma once

#include <cstddef>
#include <exception>
#include <memory>
#include <string>
#include <utility>

namespace mirror_mocap {
namespace core {

enum class InitStep { Collecting, Done, Failed };

// Initialiser: has `bool ready() const` and `std::size_t frames() const`.
template <class Initialiser>
class InitAttempts {
 public:
  // make(): a new Initialiser (unique_ptr), called with an attempt's first frame; add(Initialiser&):
  // gives it this frame; finish(Initialiser&): takes the result once it is ready, throws
  // std::exception when the attempt failed.
  template <class Make, class Add, class Finish>
  InitStep addFrame(Make&& make, Add&& add, Finish&& finish) {
    if (done_) return InitStep::Done;
    if (!current_) current_ = make();
    add(*current_);
    if (!current_->ready()) return InitStep::Collecting;
    ++attempts_;
    // The initialiser is dropped either way: it is not needed after success, and a failed one
    // holds frames the next attempt must not reuse.
    std::unique_ptr<Initialiser> attempt = std::move(current_);
    try {
      finish(*attempt);
    } catch (const std::exception& e) {
      error_ = e.what();
      return InitStep::Failed;
    }
    done_ = true;
    return InitStep::Done;
  }
  // Frames of the attempt under way.
  std::size_t frames() const { return current_ ? current_->frames() : 0; }
  std::size_t attempts() const { return attempts_; }
  // The last failed attempt's reason.
  const std::string& error() const { return error_; }

 private:
  std::unique_ptr<Initialiser> current_;
  std::string error_;
  std::size_t attempts_ = 0;
  bool done_ = false;
};

}  // namespace core
}  // namespace mirror_mocap
