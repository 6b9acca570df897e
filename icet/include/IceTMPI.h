/* IceT 2.x MPI communicator, implemented by numacomp (numacomp::icet). */
#ifndef __IceTMPI_h
#define __IceTMPI_h

#include <IceT.h>
#include <mpi.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Wraps a duplicate of mpi_comm (MPI_COMM_NULL gives ICET_COMM_NULL). Only communicators made
 * here can create numacomp contexts: numacomp composites with its own MPI transport. */
ICET_MPI_EXPORT IceTCommunicator icetCreateMPICommunicator(MPI_Comm mpi_comm);
ICET_MPI_EXPORT void icetDestroyMPICommunicator(IceTCommunicator comm);

#ifdef __cplusplus
}
#endif

#endif /* __IceTMPI_h */
