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
