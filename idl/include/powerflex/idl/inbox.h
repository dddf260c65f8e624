#pragma once
// A source of received messages of one type: what a DDS reader is to the code that consumes
// it (dds::Reader implements it) and what an in-memory queue is to that code's tests.

#include <deque>
#include <string>
#include <utility>

namespace powerflex::idl {

template <class T>
class Inbox {
 public:
  virtual ~Inbox() = default;
  /// The next message and who sent it (the writer's GUID); false when there is none.
  virtual bool Take(T* message, std::string* sender) = 0;
};

/// An Inbox that hands out what was pushed into it, in order (tests, in-process wiring).
template <class T>
class QueueInbox final : public Inbox<T> {
 public:
  void Push(T message, std::string sender = "test") {
    queue_.emplace_back(std::move(message), std::move(sender));
  }
  bool Take(T* message, std::string* sender) override {
    if (queue_.empty()) return false;
    *message = std::move(queue_.front().first);
    if (sender != nullptr) *sender = std::move(queue_.front().second);
    queue_.pop_front();
    return true;
  }
  std::size_t size() const { return queue_.size(); }

 private:
  std::deque<std::pair<T, std::string>> queue_;
};

}  // namespace powerflex::idl
