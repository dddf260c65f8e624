#pragma once
// A source of received messages of one type (Inbox) and a sink of messages to send (Outbox):
// what a DDS reader and writer are to the code that uses them (dds::Reader and dds::Writer
// implement them) and what an in-memory queue is to that code's tests.

#include <deque>
#include <string>
#include <utility>
#include <vector>

namespace powerflex::idl {

template <class T>
class Inbox {
 public:
  virtual ~Inbox() = default;
  /// The next message and who sent it (the writer's GUID); false when there is none.
  virtual bool Take(T* message, std::string* sender) = 0;
  /// The senders that have left since the last call (a writer deleted, or its participant
  /// gone), in the order they left; every message a sender sent before it left is taken after
  /// this call, so call it before taking. None by default.
  virtual std::vector<std::string> TakeGone() { return {}; }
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
  /// `sender` has left (TakeGone).
  void Leave(std::string sender) { gone_.push_back(std::move(sender)); }
  std::vector<std::string> TakeGone() override {
    std::vector<std::string> out;
    out.swap(gone_);
    return out;
  }
  std::size_t size() const { return queue_.size(); }

 private:
  std::deque<std::pair<T, std::string>> queue_;
  std::vector<std::string> gone_;
};

template <class T>
class Outbox {
 public:
  virtual ~Outbox() = default;
  /// Sends a message; false when it could not be sent (never throws).
  virtual bool Write(const T& message) = 0;
};

/// An Outbox that keeps what was written (tests).
template <class T>
class VectorOutbox final : public Outbox<T> {
 public:
  bool Write(const T& message) override {
    sent.push_back(message);
    return true;
  }
  std::vector<T> sent;
};

}  // namespace powerflex::idl
