// IceT's MPI communicator: IceT 2.1's function table over a duplicated MPI communicator.
//
// numacomp composites through its own MPI transport on the context's MPI communicator, so the
// table is not used for compositing; it is filled in because IceT codes may call it (IceT's own
// tests and examples do, through the communicator or the dev API).
#include <IceTMPI.h>

#include <cstdint>
#include <string>

#include "icet/context.hpp"

namespace numacomp::icet {

namespace {

constexpr std::uint32_t kCommMagic = 0x4E434D50;  // "NCMP"
constexpr IceTEnum kRequestMagic = 0x4E435251;    // "NCRQ"

struct CommData {
  std::uint32_t magic = kCommMagic;
  MPI_Comm comm = MPI_COMM_NULL;
};

MPI_Comm mpi(IceTCommunicator self) {
  return static_cast<CommData*>(self->data)->comm;
}

MPI_Datatype mpi_type(IceTEnum t) {
  switch (t) {
    case ICET_BOOLEAN:
    case ICET_BYTE:
      return MPI_BYTE;
    case ICET_SHORT:
      return MPI_SHORT;
    case ICET_INT:
      return MPI_INT;
    case ICET_FLOAT:
      return MPI_FLOAT;
    case ICET_DOUBLE:
      return MPI_DOUBLE;
    default:
      raise_error(ICET_INVALID_ENUM, "MPI communicator: invalid data type " + std::to_string(t));
      return MPI_DATATYPE_NULL;
  }
}

IceTCommunicator wrap(MPI_Comm dup);

IceTCommunicator duplicate(IceTCommunicator self) {
  MPI_Comm dup = MPI_COMM_NULL;
  MPI_Comm_dup(mpi(self), &dup);
  return wrap(dup);
}

void destroy(IceTCommunicator self) {
  auto* d = static_cast<CommData*>(self->data);
  if (d->comm != MPI_COMM_NULL) MPI_Comm_free(&d->comm);
  d->magic = 0;
  delete d;
  delete self;
}

IceTCommunicator subset(IceTCommunicator self, int count, const IceTInt32* ranks) {
  MPI_Group whole, part;
  MPI_Comm_group(mpi(self), &whole);
  MPI_Group_incl(whole, count, ranks, &part);
  MPI_Comm sub = MPI_COMM_NULL;
  MPI_Comm_create(mpi(self), part, &sub);  // collective over the whole communicator
  MPI_Group_free(&part);
  MPI_Group_free(&whole);
  return sub == MPI_COMM_NULL ? ICET_COMM_NULL : wrap(sub);
}

void barrier(IceTCommunicator self) {
  MPI_Barrier(mpi(self));
}

void send(IceTCommunicator self, const void* buf, int count, IceTEnum type, int dest, int tag) {
  MPI_Send(buf, count, mpi_type(type), dest, tag, mpi(self));
}

void recv(IceTCommunicator self, void* buf, int count, IceTEnum type, int src, int tag) {
  MPI_Recv(buf, count, mpi_type(type), src, tag, mpi(self), MPI_STATUS_IGNORE);
}

void sendrecv(IceTCommunicator self, const void* sendbuf, int sendcount, IceTEnum sendtype,
              int dest, int sendtag, void* recvbuf, int recvcount, IceTEnum recvtype, int src,
              int recvtag) {
  MPI_Sendrecv(sendbuf, sendcount, mpi_type(sendtype), dest, sendtag, recvbuf, recvcount,
               mpi_type(recvtype), src, recvtag, mpi(self), MPI_STATUS_IGNORE);
}

void gather(IceTCommunicator self, const void* sendbuf, int sendcount, IceTEnum type, void* recvbuf,
            int root) {
  MPI_Gather(sendbuf, sendcount, mpi_type(type), recvbuf, sendcount, mpi_type(type), root,
             mpi(self));
}

void gatherv(IceTCommunicator self, const void* sendbuf, int sendcount, IceTEnum type,
             void* recvbuf, const int* recvcounts, const int* recvoffsets, int root) {
  MPI_Gatherv(sendbuf, sendcount, mpi_type(type), recvbuf, recvcounts, recvoffsets, mpi_type(type),
              root, mpi(self));
}

void allgather(IceTCommunicator self, const void* sendbuf, int sendcount, IceTEnum type,
               void* recvbuf) {
  MPI_Allgather(sendbuf, sendcount, mpi_type(type), recvbuf, sendcount, mpi_type(type), mpi(self));
}

void alltoall(IceTCommunicator self, const void* sendbuf, int sendcount, IceTEnum type,
              void* recvbuf) {
  MPI_Alltoall(sendbuf, sendcount, mpi_type(type), recvbuf, sendcount, mpi_type(type), mpi(self));
}

IceTCommRequest make_request() {
  auto* r = new IceTCommRequestStruct;
  r->magic_number = kRequestMagic;
  r->internals = new MPI_Request(MPI_REQUEST_NULL);
  return r;
}

MPI_Request* mpi_request(IceTCommRequest r) {
  return static_cast<MPI_Request*>(r->internals);
}

void free_request(IceTCommRequest r) {
  delete mpi_request(r);
  r->magic_number = 0;
  delete r;
}

IceTCommRequest isend(IceTCommunicator self, const void* buf, int count, IceTEnum type, int dest,
                      int tag) {
  IceTCommRequest r = make_request();
  MPI_Isend(buf, count, mpi_type(type), dest, tag, mpi(self), mpi_request(r));
  return r;
}

IceTCommRequest irecv(IceTCommunicator self, void* buf, int count, IceTEnum type, int src,
                      int tag) {
  IceTCommRequest r = make_request();
  MPI_Irecv(buf, count, mpi_type(type), src, tag, mpi(self), mpi_request(r));
  return r;
}

void wait(IceTCommunicator, IceTCommRequest* request) {
  if (request == nullptr || *request == ICET_COMM_REQUEST_NULL) return;
  if ((*request)->magic_number != kRequestMagic) {
    raise_error(ICET_SANITY_CHECK_FAIL, "MPI communicator: request is not from this layer");
    return;
  }
  MPI_Wait(mpi_request(*request), MPI_STATUS_IGNORE);
  free_request(*request);
  *request = ICET_COMM_REQUEST_NULL;
}

int waitany(IceTCommunicator, int count, IceTCommRequest* requests) {
  std::vector<MPI_Request> reqs(static_cast<std::size_t>(count), MPI_REQUEST_NULL);
  for (int i = 0; i < count; ++i)
    if (requests[i] != ICET_COMM_REQUEST_NULL)
      reqs[static_cast<std::size_t>(i)] = *mpi_request(requests[i]);
  int index = MPI_UNDEFINED;
  MPI_Waitany(count, reqs.data(), &index, MPI_STATUS_IGNORE);
  if (index == MPI_UNDEFINED) {
    raise_error(ICET_INVALID_VALUE, "MPI communicator: waitany called with no active requests");
    return -1;
  }
  free_request(requests[index]);
  requests[index] = ICET_COMM_REQUEST_NULL;
  return index;
}

int comm_size(IceTCommunicator self) {
  int n = 0;
  MPI_Comm_size(mpi(self), &n);
  return n;
}

int comm_rank(IceTCommunicator self) {
  int r = 0;
  MPI_Comm_rank(mpi(self), &r);
  return r;
}

IceTCommunicator wrap(MPI_Comm dup) {
  auto* c = new IceTCommunicatorStruct{};
  c->Duplicate = duplicate;
  c->Destroy = destroy;
  c->Subset = subset;
  c->Barrier = barrier;
  c->Send = send;
  c->Recv = recv;
  c->Sendrecv = sendrecv;
  c->Gather = gather;
  c->Gatherv = gatherv;
  c->Allgather = allgather;
  c->Alltoall = alltoall;
  c->Isend = isend;
  c->Irecv = irecv;
  c->Wait = wait;
  c->Waitany = waitany;
  c->Comm_size = comm_size;
  c->Comm_rank = comm_rank;
  auto* d = new CommData;
  d->comm = dup;
  c->data = d;
  return c;
}

}  // namespace

MPI_Comm mpi_comm_of(IceTCommunicator comm) {
  if (comm == ICET_COMM_NULL || comm->Destroy != destroy || comm->data == nullptr)
    return MPI_COMM_NULL;
  const auto* d = static_cast<const CommData*>(comm->data);
  return d->magic == kCommMagic ? d->comm : MPI_COMM_NULL;
}

}  // namespace numacomp::icet

using namespace numacomp::icet;

extern "C" {

IceTCommunicator icetCreateMPICommunicator(MPI_Comm mpi_comm) {
  return guarded<IceTCommunicator>(ICET_COMM_NULL, [&]() -> IceTCommunicator {
    if (mpi_comm == MPI_COMM_NULL) return ICET_COMM_NULL;
    int initialized = 0;
    MPI_Initialized(&initialized);
    if (!initialized)
      fail(ICET_INVALID_OPERATION, "icetCreateMPICommunicator: MPI is not initialized");
    MPI_Comm dup = MPI_COMM_NULL;
    MPI_Comm_dup(mpi_comm, &dup);
    return wrap(dup);
  });
}

void icetDestroyMPICommunicator(IceTCommunicator comm) {
  guarded_void([&] {
    if (comm != ICET_COMM_NULL) comm->Destroy(comm);
  });
}

}  // extern "C"
